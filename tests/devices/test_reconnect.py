"""The port vanishing mid-stream: reported, survived, reconnected, nothing decoded lost."""

import time

import numpy as np
import pytest

import devices
from devices.base import Device, DeviceSpec


def _events(dev, seen):
    seen += [e.kind for e in dev.poll_events()]
    return seen


@pytest.mark.parametrize("protocol", ["bota", "robotiq-ft300", "ati-netft"])
def test_hang_up_and_come_back(kit, protocol):
    make, query, _expect, _faults = kit.PROTOCOLS[protocol]
    extra = "&".join(q for q in (query, "timeout=0.3" if protocol == "ati-netft" else "") if q)
    with make(rate_hz=500) as emu, devices.open(kit.url_for(emu, extra)) as dev:
        seen: list[str] = []
        assert kit.wait_for(lambda: dev.counters.samples >= 50)
        emu.hang_up()
        assert kit.wait_for(lambda: "disconnected" in _events(dev, seen), timeout=5)
        assert not dev.connected
        before = dev.poll()  # everything decoded before the hang-up is still there
        n_before = dev.counters.samples
        assert len(before) == n_before >= 50
        assert [s.seq for s in before] == list(range(1, n_before + 1))
        t_end = time.monotonic() + 0.4  # the caller keeps running while the port is gone
        while time.monotonic() < t_end:
            assert dev.poll() == []
            time.sleep(0.02)
        emu.restart()
        assert kit.wait_for(lambda: "reconnected" in _events(dev, seen), timeout=5)
        after = kit.collect(dev, lambda s: len(s) >= 50)
        assert len(after) >= 50 and all(s.valid for s in after)
        assert after[0].seq == n_before + 1  # numbering continues: nothing lost or repeated
        assert dev.counters.reconnects == 1 and dev.counters.disconnects == 1
        assert seen[:2] == ["connected", "disconnected"] and seen[-1] == "reconnected"


def test_emulator_scheduled_hangup(kit):
    from devices.emulators.base import Faults
    from devices.emulators.bota import BotaEmulator

    faults = Faults(hangup_after=0.3, hangup_for=0.3)
    with BotaEmulator(rate_hz=400, faults=faults) as emu:
        with devices.open(kit.url_for(emu, "sinc=26")) as dev:
            assert kit.wait_for(lambda: dev.counters.reconnects >= 1, timeout=5)
            assert emu.injected["hangup"] >= 1


class _Handle(Device):
    """A hardware double below the base class: records what reached the 'wire'."""

    scheme = "test-handle"
    kind = "handle"
    SPEC = DeviceSpec(max_force=5.0)

    def _connect(self):
        self.wire: list = getattr(self, "wire", [])
        self.unplug = False

    def _read(self):
        time.sleep(0.005)
        if self.unplug:
            self.wire.append("unplugged")
            raise devices.Disconnected("cable pulled")
        return self.handle_samples(np.zeros((1, 3)), self.clock.now_ns())

    def _send_force(self, f):
        self.wire.append(("force", f.tolist()))

    def _event(self, kind, message=""):
        self.wire.append(("event", kind))
        super()._event(kind, message)


def test_handle_zeroes_force_before_reporting_disconnect(kit):
    dev = _Handle("x").open()
    try:
        sent = dev.set_force([30.0, 0.0, 40.0])  # clamped to max_force
        assert np.allclose(sent, [3.0, 0.0, 4.0])
        assert np.allclose(dev.set_force([np.nan, 1.0, 1.0]), 0.0)  # NaN never goes out
        dev.reconnect = False
        dev.unplug = True
        assert kit.wait_for(lambda: ("event", "disconnected") in dev.wire)
        i = dev.wire.index("unplugged")
        assert dev.wire[i + 1] == ("force", [0.0, 0.0, 0.0])
        assert dev.wire[i + 2] == ("event", "disconnected")
    finally:
        dev.close()
