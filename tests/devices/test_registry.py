"""Opening by URL: schemes, options, entry-point plugins, device files, calibration, tare."""

import sys
import textwrap

import numpy as np
import pytest

import devices
from common import rotations as rot
from common.errors import UserError
from devices.calibration import Calibration
from devices.registry import parse_url


def test_parse_url():
    assert parse_url("bota:///dev/ttyUSB0?baud=230400") == ("bota", "/dev/ttyUSB0",
                                                            {"baud": "230400"})
    assert parse_url("mock://sine") == ("mock", "sine", {})
    assert parse_url("line://COM3?pattern=a%3D(%3FP<fz>%5Cd%2B)")[2] == {
        "pattern": r"a=(?P<fz>\d+)"}
    with pytest.raises(devices.DeviceError, match="not a device URL"):
        parse_url("/dev/ttyUSB0")


def test_nested_pyserial_url_keeps_its_own_query(kit, capfd):
    make, query, _e, _f = kit.PROTOCOLS["bota"]
    with make(auto_stream=False) as emu:
        url = f"bota://spy://{emu.port}?all&sinc=26"
        with devices.open(url) as dev:
            assert dev.options["sinc"] == 26
            assert dev.transport.port == f"spy://{emu.port}?all="
            emu.write_raw(emu.script(["good"] * 3))
            assert len(kit.collect(dev, lambda s: len(s) >= 3)) == 3
    text = capfd.readouterr().err  # pyserial's spy:// logged the real traffic both ways
    assert "TX   0000  43 " in text and " RX " in text  # 0x43 = 'C', the first command


@pytest.mark.parametrize("port, why", [
    ("spy:///dev/null?file=/tmp/x", "spy:// may log to stderr only"),
    ("spy:///dev/null?fi%6Ce=/tmp/x", "spy:// may log to stderr only"),
    ("alt:///dev/null?class=Serial", "pyserial URL alt:// is not allowed for a device"),
])
def test_pyserial_url_handlers_that_write_files_or_pick_classes_are_refused(port, why, tmp_path):
    """Issue 12: ``bota://spy:///PORT?file=/path`` let a config write any file."""
    with pytest.raises(devices.DeviceOptionError, match=why):
        devices.create(f"bota://{port}")


def test_option_errors_are_one_line():
    with pytest.raises(devices.DeviceOptionError, match=r"unknown option 'bogus' \(known: "):
        devices.create("mock://sine?bogus=1")
    with pytest.raises(devices.DeviceOptionError, match="option rate='fast': must be float"):
        devices.create("mock://sine?rate=fast")
    with pytest.raises(devices.DeviceOptionError, match="option axes=4: must be one of 3, 6"):
        devices.create("optoforce:///dev/null?axes=4")
    with pytest.raises(devices.DeviceError, match="no driver for scheme 'nosuch'"):
        devices.create("nosuch://x")
    with pytest.raises(devices.DeviceOptionError, match="unknown mock 'triangle'"):
        devices.create("mock://triangle")
    for scheme in ("falcon", "forcedimension"):
        with pytest.raises(devices.DeviceOptionError,
                           match=rf"'first' is not a device index \({scheme}://0, "):
            devices.create(f"{scheme}://first")


def test_third_party_driver_found_by_entry_point(tmp_path, monkeypatch):
    pkg = tmp_path / "labsensor"
    pkg.mkdir()
    (pkg / "__init__.py").write_text(textwrap.dedent("""
        import numpy as np
        from devices import Device

        class LabSensor(Device):
            scheme = "labsensor"
            description = "a lab's own sensor"
            def _connect(self):
                self.info.serial = "LAB-1"
            def _uses_thread(self):
                return False
            def _pump(self):
                self._deliver(self.force_samples(np.ones((1, 6)), self.clock.now_ns()))
    """))
    dist = tmp_path / "labsensor-1.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: labsensor\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text("[interact.devices]\nlabsensor = labsensor:LabSensor\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    assert "labsensor" in devices.schemes()
    with devices.open("labsensor://bench?scale=2", clock=devices.SimClock()) as dev:
        assert type(dev).__module__ == "labsensor" and dev.info.serial == "LAB-1"
        assert np.allclose(dev.poll()[0].force, 2.0)
    sys.modules.pop("labsensor", None)


def test_broken_entry_point_is_a_clear_error(tmp_path, monkeypatch):
    dist = tmp_path / "broken-1.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: broken\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text("[interact.devices]\nbroken = no_such_mod:X\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(devices.DeviceError, match="entry point 'no_such_mod:X' failed to load"):
        devices.create("broken://x")


def test_device_file_calibration_mount_spec(tmp_path):
    f = tmp_path / "stick.toml"
    f.write_text(textwrap.dedent("""
        url = "mock://constant?force=1,0,0&torque=0,0,1"
        name = "push stick"
        [options]
        rate = 100.0
        [calibration]
        scale = [2, 2, 2, 1, 1, 1]
        offset = 0.5
        [mount]
        target = "body"
        rotation_deg = [0, 0, 90]
        translation = [0.0, 1.2, 0.1]
        [spec]
        force_range = [100, 100, 100]
    """))
    clk = devices.SimClock()
    with devices.open(str(f), clock=clk) as dev:
        clk.advance(0.05)
        s = dev.poll()[0]
    assert dev.name == "push stick" and dev.info.rate_hz == 100.0
    assert dev.info.spec.force_range == (100.0, 100.0, 100.0)
    # measured (2*1+0.5, 0.5, 0.5) rotated +90 deg about z: (x, y) -> (-y, x)
    assert np.allclose(s.force, [-0.5, 2.5, 0.5]) and np.allclose(s.torque, [-0.5, 0.5, 1.5])
    assert dev.calibration.target == "body"
    assert np.allclose(dev.calibration.translation, [0, 1.2, 0.1])


def test_device_file_errors_name_file_and_key(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text('url = "mock://sine"\n[mount]\ntarget = "moon"\n')
    with pytest.raises(UserError, match=r"bad.toml: \[mount\] target = 'moon': must be"):
        devices.create(str(f))
    f.write_text('url = "mock://sine"\n[calibration]\nscael = 2\n')
    with pytest.raises(UserError, match=r"\[calibration\] scael: unknown key"):
        devices.create(str(f))


def test_tare_at_start_and_on_command():
    clk = devices.SimClock()
    with devices.open("mock://constant?force=3,4,5&tare=start&tare_samples=10",
                      clock=clk) as dev:
        clk.advance(0.02)
        got = dev.poll()
        assert [s.valid for s in got[:10]] == [False] * 10  # no bias yet: not applied
        assert got[0].extras["invalid"] == "taring"
        assert all(s.valid and np.allclose(s.force, 0) for s in got[10:])
        assert dev.counters.invalid == 0  # taring is not a device fault
    with devices.open("mock://constant?force=1,1,1") as dev:
        bias = dev.tare(20)
        assert np.allclose(bias, [1, 1, 1, 0, 0, 0])
        dev.poll()
        s = dev.read(timeout=1.0)
        assert np.allclose(s.force, 0)


def test_calibration_pose_mount():
    cal = Calibration(rotation=rot.to_matrix(rot.from_euler_xyz([90, 0, 0])), translation=[1, 2, 3],
                      target="world")
    p = cal.mount_position(np.array([[0.0, 1.0, 0.0]]))
    assert np.allclose(p, [[1, 2, 4]])  # y rotated onto z, then translated
    q = cal.mount_orientation(np.array([[1.0, 0, 0, 0]]))
    assert np.allclose(q, [[np.cos(np.pi / 4), np.sin(np.pi / 4), 0, 0]])
    assert np.allclose(cal.to_device_force([0, 0, 1]), [0, 1, 0])


def test_every_shipped_device_file_loads():
    from common.configfile import CONFIG_DIR

    files = sorted((CONFIG_DIR / "devices").glob("*.toml"))
    assert len(files) >= 8
    for f in files:
        dev = devices.create(str(f), clock=devices.SimClock())
        assert dev.name and dev.scheme
        if dev.scheme == "mock":
            with dev:
                dev.clock.advance(2.0)
                assert dev.poll()


def test_drivers_own_their_facts():
    """Discovery and the udev rules know exactly the USB ids the drivers declare; a serial
    driver's baud option defaults to its BAUD."""
    from devices.discovery import known, known_devices
    from devices.drivers.spacemouse import MODELS, SpaceMouseDevice
    from devices.registry import BUILTIN, driver_class, schemes
    from devices.serialdevice import SerialDevice

    declared = {(u.vid, u.pid) for s in schemes() if s != "mock"  # entry points too
                for u in driver_class(s).USB_IDS}
    assert {(d.vid, d.pid) for d in known_devices()} == declared
    assert {(u.vid, u.pid) for u in SpaceMouseDevice.USB_IDS} == set(MODELS)
    assert known(0x256F, 0xC635).name == "3Dconnexion SpaceMouse Compact"
    assert known(0x256F, 0xC635).bus == "hid" and known(0x04D8, 0x000A).bus == "serial"
    for s in BUILTIN:
        cls = driver_class(s) if s != "mock" else None
        if cls is not None and issubclass(cls, SerialDevice):
            baud = [o for o in cls.OPTIONS if o.name == "baud"]
            assert len(baud) == 1 and baud[0].default == cls.BAUD, s
