"""The haptic loop closed end to end: emulated devices below their real drivers, the
coupling, MuJoCo, and the force back to the device."""

from __future__ import annotations

import time

import numpy as np
import pytest

import devices
from devices import usbio
from devices.emulators.base import Faults
from devices.emulators.diy_handle import DIYHandleEmulator
from devices.emulators.falcon import EmulatedFalcon, FalconBackend
from devices.errors import DeviceError
from interact.haptics import HapticLink
from sim.config import load_sim_config
from sim.coupling import CouplingConfig


def run(link: HapticLink, ticks: int | None = None, each=None, until=None,
        cap_s: float = 60.0) -> list[np.ndarray]:
    """Tick at about 1 kHz (the devices run on the wall clock): ``ticks`` ticks, or until
    ``until()`` holds. ``each(t)`` sees ``t`` on the link's own count (1 ms a tick), so what
    it does follows the ticks, not the machine's speed; ``cap_s`` only bounds a hang."""
    out = []
    t0 = time.perf_counter()
    next_t = t0
    k = 0
    while (ticks is None or k < ticks) and not (until is not None and until()):
        assert time.perf_counter() - t0 < cap_s, "the handle never got there"
        if each is not None:
            each(k * 0.001)
        out.append(link.tick())
        k += 1
        next_t += 0.001
        time.sleep(max(0.0, next_t - time.perf_counter()))
    return out


def test_falcon_pushes_the_character_and_feels_it():
    emu = EmulatedFalcon(preloaded=True, home_frames=1, hand_stiffness=1000.0)
    with usbio.using(FalconBackend([emu])), devices.open("falcon://0") as dev:
        deadline = time.monotonic() + 2
        while not (dev.poll() and dev.homed == 7) and time.monotonic() < deadline:
            time.sleep(0.01)
        link = HapticLink.build(load_sim_config(), 1, [dev], [CouplingConfig()])
        # the ticks before its first good sample are no release (in a long test process it
        # came up to 35 ticks after the start)
        run(link, until=lambda: bool(link.coupling.active[0]))
        released = link.released.copy()
        r0 = link.world.state().r[0].copy()
        gap, contact = [], []

        def move_hand(t: float) -> None:  # the user pushes the grip 5 cm in over 0.5 s
            emu.hand = np.array([0.0, 0.0, 0.11 - 0.05 * min(t / 0.5, 1.0)])
            gap.append(emu.p[2] - emu.hand[2])
            contact.append(link.coupling.contact_force_on(0))

        forces = np.array(run(link, 1200, move_hand))[:, 0]
    moved = link.world.state().r[0] - r0
    assert moved[2] < -0.02  # the character was pushed back
    assert np.linalg.norm(forces, axis=1).max() <= 8.9 + 1e-9
    pushing = np.linalg.norm(np.array(contact), axis=1) > 20.0  # N on the character
    assert pushing.sum() > 50
    # meanwhile the handle is pushed toward the user (but for the instant the proxy's own
    # momentum carries it into the body, when the spring briefly pulls it back)
    felt = forces[pushing, 2]
    assert (felt > 0).mean() > 0.8 and np.median(felt) > 0.5
    assert max(gap) > 0.002  # the motors really pushed the emulated grip back off the hand
    assert (link.released - released).max() < 5  # it stayed valid and coupled throughout


def test_nan_samples_release_the_proxy_and_never_reach_mujoco():
    with DIYHandleEmulator(faults=Faults(nan=0.3), seed=1, rate_hz=1000) as emu, \
            devices.open(f"diy-handle://{emu.port}?rate=1000") as dev:
        link = HapticLink.build(load_sim_config(), 1, [dev], [CouplingConfig()])
        finite = []
        run(link, each=lambda t: finite.append(np.isfinite(link.world.data.xfrc_applied).all()),
            until=lambda: emu.injected["nan"] > 10 and link.released[0] > 10)
    assert all(finite) and np.isfinite(link.world.data.qpos).all()
    assert link.coupling.observed_energy[0] >= -1e-3


def test_a_hung_handle_is_released_and_gets_zero_force():
    with DIYHandleEmulator(rate_hz=500) as emu, \
            devices.open(f"diy-handle://{emu.port}?rate=500&silence=0.15") as dev:
        link = HapticLink.build(load_sim_config(), 1, [dev],
                                [CouplingConfig(offset=(0.0, 1.1, 0.2))])
        run(link, until=lambda: link.coupling.active[0])
        emu.frozen = True
        run(link, until=lambda: any(k == "disconnected" for _, k, _ in link.events))
        assert not link.coupling.active[0]
        assert not link.coupling.device_force.any()
        assert emu.forces[-1][1] == (0.0,)


def test_a_spacemouse_moves_its_proxy_by_rate_control(tmp_path):
    cap = tmp_path / "push_right.txt"
    report = "01 " + (350).to_bytes(2, "little", signed=True).hex() + " 00 00 00 00"
    cap.write_text("\n".join([report] * 60 + ["01 00 00 00 00 00 00"]) + "\n")
    with devices.open(f"spacemouse://?emulate={cap}&speed=0.5&deadzone=0") as dev:
        cc = CouplingConfig(scale=1.0, offset=(1.0, 1.0, 1.0))
        link = HapticLink.build(load_sim_config(), 1, [dev], [cc])
        run(link, until=lambda: dev.counters.samples >= 61)  # every report of the capture
        run(link, 50)
    p, _ = link.coupling.proxy_state()
    assert p[0, 0] > 1.1 and abs(p[0, 1] - 1.0) < 0.01 and abs(p[0, 2] - 1.0) < 0.01


def test_force_devices_are_not_coupled():
    with devices.open("mock://constant") as dev, pytest.raises(DeviceError, match="no position"):
        HapticLink.build(load_sim_config(), 1, [dev], [CouplingConfig()])
