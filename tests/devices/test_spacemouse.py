"""SpaceMouse: report layouts, buttons, interface choice, rate control, errors — the real
driver over a fake hidapi fed with report bytes."""

from __future__ import annotations

import re
import time
from pathlib import Path

import numpy as np
import pytest

import devices
from devices import hidio
from devices.drivers.spacemouse import MODELS, dead_zone, parse_report
from devices.emulators.hidfake import FakeHidApi, FakeHidInterface
from devices.emulators.spacemouse import SpaceMouseReplay

PROTOCOLS_MD = Path("/work/shared/PROTOCOLS.md")
COMPACT = bytes.fromhex("01 12 00 00 00 f8 00")  # a real SpaceMouse Compact report


def write_capture(tmp_path: Path, lines: list[str], ids: str = "256f:c635") -> Path:
    p = tmp_path / "capture.txt"
    p.write_text(f"# device {ids}\n" + "\n".join(lines) + "\n")
    return p


def le16(*values: int) -> str:
    return " ".join(v.to_bytes(2, "little", signed=True).hex() for v in values)


def test_compact_report_before_axis_mapping():
    assert parse_report(COMPACT) == {"translation": (18, 0, 248)}
    assert parse_report(COMPACT, "split") == {"translation": (18, 0, 248)}


def test_both_layouts_and_buttons_decode():
    split_rot = bytes.fromhex("02" + le16(-5, 300, -350))
    assert parse_report(split_rot) == {"rotation": (-5, 300, -350)}
    combined = bytes.fromhex("01" + le16(1, -2, 3, -400, 500, -6))
    assert parse_report(combined) == {"translation": (1, -2, 3), "rotation": (-400, 500, -6)}
    assert parse_report(combined, "combined") == parse_report(combined)
    # a combined device never sends 0x02; a split report 0x01 is 7 bytes
    assert parse_report(split_rot, "combined") == {}
    assert parse_report(bytes.fromhex("03 05 80 01")) == {"buttons": 0x018005}
    assert parse_report(bytes.fromhex("17 64")) == {}  # battery report: ignored


def test_every_model_in_protocols_is_known():
    text = PROTOCOLS_MD.read_text()
    section = text[text.index("### 3Dconnexion SpaceMouse"):text.index("### Vernier")]
    ids = set()
    for vid, rest in re.findall(r"VID 0x([0-9A-F]{4}):(.*?)(?=VID 0x|- Usage)", section, re.S):
        for pid in re.findall(r"\bc6[0-9a-f]{2}\b", rest):
            ids.add((int(vid, 16), int(pid, 16)))
    assert len(ids) >= 20
    assert ids <= set(MODELS)
    combined = {pid for (_, pid), (_, layout) in MODELS.items() if layout == "combined"}
    assert {0xC62E, 0xC62F, 0xC631, 0xC632, 0xC633, 0xC652} <= combined


def test_replay_through_driver_maps_axes_into_world(tmp_path, kit):
    cap = write_capture(tmp_path, ["01 12 00 00 00 f8 00", "02 " + le16(0, 0, 175),
                                   "03 02", "01 " + le16(0, 0, 0), "02 " + le16(0, 0, 0),
                                   "03 00"])
    url = f"spacemouse://?emulate={cap}&deadzone=0&speed=0.35&rot_speed=2"
    with devices.open(url) as dev:
        assert dev.info.model == "SpaceMouse Compact"
        got = kit.poll_n(dev, 6)
    assert [s.extras["axes"] for s in got[:2]] == [[18, 0, 248, 0, 0, 0], [18, 0, 248, 0, 0, 175]]
    # world = (X, -Z, Y) for translation: 0.35 m/s per 350 counts
    assert np.allclose(got[0].extras["velocity"], [0.018, -0.248, 0.0])
    # rotations map the same way: Rz (HID) -> -y (world), 2 rad/s per 350 counts
    assert np.allclose(got[1].extras["angular_velocity"], [0.0, -1.0, 0.0])
    assert [s.buttons for s in got] == [0, 0, 2, 2, 2, 0]
    assert all(s.valid and s.kind == "pose" for s in got)
    # rate control: each step moves by the velocity in effect times the elapsed time
    for a, b in zip(got[:3], got[1:4], strict=True):
        dt = (b.t_arrival_ns - a.t_arrival_ns) * 1e-9
        assert np.allclose(b.position - a.position, np.array(a.extras["velocity"]) * dt)
    assert got[-1].position[1] < 0  # the cap was pressed down: the pose moved down
    assert got[-1].orientation[0] < 1.0  # and it turned


def test_dead_zone_and_gain():
    u = np.array([0.04, -0.05, 0.525, -1.0, 3.0])
    assert np.allclose(dead_zone(u, 0.05), [0.0, 0.0, 0.5, -1.0, 2.0])


def test_idle_while_held_keeps_moving(tmp_path, kit):
    cap = write_capture(tmp_path, ["01 " + le16(350, 0, 0)])
    with devices.open(f"spacemouse://?emulate={cap}&deadzone=0&speed=1&idle_ms=10") as dev:
        got = kit.poll_n(dev, 8)
    assert len(got) >= 8
    assert got[-1].position[0] > got[1].position[0] > 0  # held: keeps integrating


def test_receiver_with_several_interfaces_picks_the_multi_axis_one(kit):
    ids = (0x256F, 0xC652)
    keyboard = FakeHidInterface(vendor_id=ids[0], product_id=ids[1], path=b"1-4:1.0",
                                usage_page=0x0C, usage=0x01, interface_number=0)
    keyboard.push(bytes.fromhex("01" + le16(999, 999, 999, 999, 999, 999)))
    vendor = FakeHidInterface(vendor_id=ids[0], product_id=ids[1], path=b"1-4:1.1",
                              usage_page=0xFF00, usage=0x01, interface_number=1)
    axes = SpaceMouseReplay([bytes.fromhex("01" + le16(10, 20, 30, 40, 50, 60)),
                             bytes.fromhex("03 01")], ids, path=b"1-4:1.2",
                            interface_number=2)
    fake = FakeHidApi([keyboard, vendor, axes])
    with hidio.using(fake), devices.open("spacemouse://") as dev:
        assert dev.info.port == "1-4:1.2"
        assert dev.info.model == "3Dconnexion Universal Receiver"
        got = kit.poll_n(dev, 2)
    assert got[0].extras["axes"] == [10, 20, 30, 40, 50, 60]
    assert got[1].buttons == 1
    assert keyboard.opens == 0 and vendor.opens == 0


def test_serial_number_selects_the_device():
    a = SpaceMouseReplay([COMPACT], serial="AAA", path=b"/x/a")
    b = SpaceMouseReplay([COMPACT], serial="BBB", path=b"/x/b")
    with hidio.using(FakeHidApi([a, b])), devices.open("spacemouse://BBB") as dev:
        assert dev.info.serial == "BBB" and b.opens == 1 and a.opens == 0


def test_absent_device_is_one_line_error():
    with hidio.using(FakeHidApi([])), pytest.raises(devices.DeviceNotFound) as e:
        devices.open("spacemouse://XYZ")
    assert "no SpaceMouse with serial number XYZ found" in str(e.value)
    assert "\n" not in str(e.value)


def test_permission_denied_names_udev_rules():
    class Locked(SpaceMouseReplay):
        def on_open(self) -> None:
            raise PermissionError(13, "Permission denied")

    with hidio.using(FakeHidApi([Locked([COMPACT], path=b"/dev/hidraw7")])), \
            pytest.raises(devices.DevicePermissionError) as e:
        devices.open("spacemouse://")
    assert "/dev/hidraw7" in str(e.value) and "70-interact.rules" in str(e.value)


def test_unplug_is_a_disconnect_then_reconnect(kit):
    iface = SpaceMouseReplay([COMPACT] * 1000, rate_hz=500)
    with hidio.using(FakeHidApi([iface])), devices.open("spacemouse://") as dev:
        assert kit.poll_n(dev, 3)
        iface.unplug()
        time.sleep(0.1)
        iface.plug()
        deadline = time.monotonic() + 3
        kinds: list[str] = []
        while "reconnected" not in kinds and time.monotonic() < deadline:
            kinds += [e.kind for e in dev.poll_events()]
            dev.poll()
            time.sleep(0.02)
    assert kinds.index("disconnected") < kinds.index("reconnected")
    assert dev.counters.disconnects == 1 and dev.counters.reconnects == 1


def test_bad_options_and_captures_are_one_line_errors(tmp_path):
    cap = write_capture(tmp_path, ["01 12 00", "zz 00"])
    with pytest.raises(devices.DeviceOptionError, match=r"capture.txt:3: not a hex report"):
        devices.create(f"spacemouse://?emulate={cap}")
    with pytest.raises(devices.DeviceOptionError, match="signed permutation"):
        devices.create("spacemouse://?axes=x,x,y")
    with pytest.raises(devices.DeviceOptionError, match="cannot read the capture"):
        devices.create(f"spacemouse://?emulate={tmp_path / 'none.txt'}")


def test_cli_replays_a_capture(tmp_path):
    import json
    import subprocess
    import sys

    cap = write_capture(tmp_path, ["01 12 00 00 00 f8 00", "03 01"])
    r = subprocess.run([sys.executable, "-m", "interact", "devices", "read",
                        f"spacemouse://?emulate={cap}", "--json", "--count", "2"],
                       capture_output=True, text=True, timeout=60,
                       cwd=Path(__file__).resolve().parents[2])
    assert r.returncode == 0, r.stderr
    rows = [json.loads(line) for line in r.stdout.splitlines()]
    assert rows[0]["extras"]["axes"][:3] == [18, 0, 248] and rows[1]["buttons"] == 1
    assert all({"t", "position", "buttons", "valid"} <= set(row) for row in rows)
