"""The haptic handles labs own: ``touch://`` (pyOpenHaptics) and ``forcedimension://``
(forcedimension-core) each against a fake of its vendor package at the import boundary;
``inverse3://`` against the emulated device on a pty, and that emulator against Haply's own
HaplyHardwareAPI. Also: the entry points, and the one line a missing package gives."""

from __future__ import annotations

import sys
import time

import numpy as np
import pytest

import devices
from devices import registry, vendor
from devices.drivers.forcedimension import ForceDimensionDevice
from devices.drivers.inverse3 import DEFAULT_ORIGIN, ReplyParser
from devices.drivers.touch import TouchDevice
from devices.emulators.base import Faults
from devices.emulators.forcedimension import EmulatedFD, FakeForceDimension
from devices.emulators.inverse3 import Inverse3Emulator
from devices.emulators.openhaptics import EmulatedTouch, FakeOpenHaptics
from devices.errors import DeviceError

ORIGIN = np.array([float(v) for v in DEFAULT_ORIGIN.split(",")])


def still_at(target, axes=slice(None)):
    """A predicate: the handle rests at ``target`` (m) on ``axes``."""
    return lambda s: (np.abs(s.position[axes] - target).max() < 5e-5
                      and np.abs(s.velocity).max() < 2e-3)


def settle(dev, pred, timeout: float = 10.0):
    """Poll until ``pred(last sample)``; the last sample (or None)."""
    last = None
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        got = dev.poll()
        if got:
            last = got[-1]
            if pred(last):
                return last
        time.sleep(0.01)
    return last


def wait_event(dev, kind: str, timeout: float = 10.0) -> list:
    seen: list = []
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        dev.poll()
        seen += dev.poll_events()
        if any(e.kind == kind for e in seen):
            return seen
        time.sleep(0.01)
    raise AssertionError(f"no {kind!r} event (saw {[e.kind for e in seen]})")


def test_the_three_schemes_come_from_the_entry_point_group():
    found = registry.schemes()
    for scheme, cls in (("touch", TouchDevice), ("forcedimension", ForceDimensionDevice)):
        assert found[scheme].endswith("(entry point)")
        assert registry.driver_class(scheme) is cls
    assert registry.driver_class("inverse3").kind == "handle"


# --- touch:// -----------------------------------------------------------------------------
def test_touch_reads_limits_position_and_renders_force_through_the_package_calls():
    touch = EmulatedTouch(hand=(0.01, -0.005, 0.0))
    with vendor.using(vendor.OPENHAPTICS, FakeOpenHaptics(touch)):
        with devices.open("touch://") as dev:
            spec = dev.info.spec
            assert spec.max_force == pytest.approx(0.88)  # continuous, not the 3.3 N peak
            assert spec.max_stiffness == pytest.approx(1260.0)  # 1.26 N/mm
            assert spec.workspace_min == pytest.approx((-0.08, -0.06, -0.035))  # centred
            s = settle(dev, still_at([0.01, -0.005, 0.0]))
            assert s.position == pytest.approx([0.01, -0.005, 0.0], abs=1e-4)  # mm -> m
            dev.set_force([0.6, 0.0, 0.0])
            s = settle(dev, still_at(0.012, 0))
            assert s.position[0] == pytest.approx(0.01 + 0.6 / touch.hand_stiffness, abs=1e-4)
            assert s.force_command == pytest.approx([0.6, 0.0, 0.0])
            assert (0.6, 0.0, 0.0) in touch.forces
        assert touch.forces[-1] == (0.0, 0.0, 0.0)  # close zeroes the output
        assert not touch.initialised


def test_touch_peak_limit_and_reconnect_after_unplug():
    touch = EmulatedTouch()
    with vendor.using(vendor.OPENHAPTICS, FakeOpenHaptics(touch)):
        with devices.open("touch://?force_limit=peak") as dev:
            assert dev.info.spec.max_force == pytest.approx(3.3)
            dev.set_force([0.2, 0.0, 0.0])
            assert settle(dev, lambda s: s.force_command[0] == pytest.approx(0.2))
            touch.unplug()
            wait_event(dev, "disconnected")
            rendered = len(touch.forces)
            touch.plug()
            wait_event(dev, "reconnected")
            assert settle(dev, lambda s: True) is not None
            # the command from before the loss is not rendered again: zero until a new one
            assert touch.forces[rendered:] and set(touch.forces[rendered:]) == {(0.0, 0.0, 0.0)}


def test_touch_unknown_device_name_is_one_line():
    with vendor.using(vendor.OPENHAPTICS, FakeOpenHaptics()):
        with pytest.raises(DeviceError, match=r"touch://Left Arm: OpenHaptics could not "
                                              r"initialise device 'Left Arm'"):
            devices.open("touch://Left Arm")


def test_missing_package_or_sdk_says_what_to_install(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "pyOpenHaptics", None)
    with pytest.raises(DeviceError) as exc:
        devices.open("touch://")
    assert str(exc.value) == "touch://: needs the pyOpenHaptics package: pip install " \
                             "'interact[touch]'"
    monkeypatch.delitem(sys.modules, "pyOpenHaptics")
    # installed, but its import fails loading the vendor's C library (as CDLL does)
    pkg = tmp_path / "forcedimension_core"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "dhd.py").write_text("raise ImportError('There were problems loading libdrd')\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(DeviceError, match=r"^forcedimension://: forcedimension-core is "
                                          r"installed but cannot load libdrd from the Force "
                                          r"Dimension SDK .*; install it, or try \?emulate=1$"):
        devices.open("forcedimension://")


# --- forcedimension:// ----------------------------------------------------------------------
def test_forcedimension_maps_the_sdk_frame_and_renders_force():
    fd = EmulatedFD(hand=(0.02, 0.0, 0.0))  # SDK frame: 2 cm toward the user
    with vendor.using(vendor.FORCEDIMENSION, FakeForceDimension(fd)):
        with devices.open("forcedimension://0") as dev:
            assert dev.info.model == "Force Dimension omega.3"
            assert dev.info.serial == "11001"
            assert dev.info.spec.max_force == pytest.approx(12.0)
            s = settle(dev, still_at([0.0, 0.0, 0.02]))
            assert s.position == pytest.approx([0.0, 0.0, 0.02], abs=1e-4)  # -> handle +z
            dev.set_force([2.0, 0.0, 0.0])  # handle +x (right) = SDK +y
            s = settle(dev, still_at(2.0 / fd.hand_stiffness, 0))
            assert s.position[0] == pytest.approx(2.0 / fd.hand_stiffness, abs=1e-4)
            assert fd.forces[-1] == pytest.approx((0.0, 2.0, 0.0))
            fd.unplug()
            wait_event(dev, "disconnected")
            fd.plug()
            wait_event(dev, "reconnected")
        assert fd.forces[-1] == (0.0, 0.0, 0.0) and not fd.is_open


def test_forcedimension_absent_device_is_one_line():
    with vendor.using(vendor.FORCEDIMENSION, FakeForceDimension()):
        with pytest.raises(DeviceError, match=r"^forcedimension://1: no Force Dimension "
                                              r"device #1 \(the SDK sees 1;"):
            devices.open("forcedimension://1")


# --- inverse3:// ------------------------------------------------------------------------------
def test_inverse3_over_the_pty_emulator():
    hand = ORIGIN + [0.0, -0.03, 0.01]  # Haply frame: 3 cm toward the user, 1 cm up
    with Inverse3Emulator(hand=hand, heartbeat_s=0.005,
                          faults=Faults.parse("garbage=0.05"), seed=3) as emu:
        with devices.open(emu.driver_url()) as dev:
            assert dev.info.serial == bytes(range(0x10, 0x20)).hex()
            s = settle(dev, still_at([0.0, 0.01, 0.03]))
            assert s.position == pytest.approx([0.0, 0.01, 0.03], abs=1e-4)
            dev.set_force([1.5, 0.0, -1.5])  # right and away from the user
            s = settle(dev, still_at(1.5 / emu.hand_stiffness, 0))
            assert s.position[0] == pytest.approx(1.5 / emu.hand_stiffness, abs=1e-4)
            assert emu.forces[-1] == pytest.approx((1.5, 1.5, 0.0))  # Haply: +x, +y away
            emu.hang_up()
            wait_event(dev, "disconnected")
            emu.restart()
            wait_event(dev, "reconnected")
            assert settle(dev, lambda s: True) is not None
            assert emu.heartbeats > 0 and emu.injected["garbage"] > 0
            assert dev.counters.resyncs > 0  # garbage runs, counted; heartbeats skipped
        assert emu.forces[-1] == (0.0, 0.0, 0.0)


def test_inverse3_parser_skips_notifications_and_counts_garbage_runs():
    p = ReplyParser()
    state = bytes([0x2B]) + np.arange(6, dtype="<f4").tobytes()
    got = p.feed(b"\x01\x02" + bytes([0xBA, 2, 2, 9, 9]) + state[:10])
    assert got == [] and p.notifications == 1 and p.skipped == 1
    assert p.feed(state[10:]) == [(0x2B, state[1:])]


def test_inverse3_silent_port_is_a_handshake_error(tmp_path):
    with Inverse3Emulator() as emu:
        emu.on_input = lambda data: None  # a serial port that answers nothing
        with pytest.raises(DeviceError, match="no answer to the wake-up command"):
            devices.open(emu.driver_url())


def test_the_emulator_speaks_what_haplys_own_library_speaks():
    haply = pytest.importorskip("HaplyHardwareAPI")
    hand = ORIGIN + [0.01, 0.02, -0.03]
    with Inverse3Emulator(hand=hand, heartbeat_s=0.002) as emu:
        stream = haply.SerialStream(emu.port)  # held: the library keeps no reference to it
        inverse3 = haply.Inverse3(stream)
        info = inverse3.device_wakeup_dict()
        assert info["device_id"] == emu.info.device_id
        assert info["device_model_number"] == emu.info.model
        assert info["device_id_ext"].bytes == emu.info.uuid
        for _ in range(20):  # heartbeats interleave: the library must skip them too
            position, velocity = inverse3.end_effector_force([0.5, -0.25, 0.0])
            time.sleep(0.003)
        assert emu.forces[-1] == pytest.approx((0.5, -0.25, 0.0))
        assert position == pytest.approx(emu.x.tolist(), abs=1e-6)
        assert emu.heartbeats > 0
