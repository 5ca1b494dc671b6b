"""The command line: devices list/read/udev, emulate, and one-line errors with exit code 2."""

import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

from common.configfile import CONFIG_DIR
from interact.cli import main

INTERACT = [sys.executable, "-m", "interact"]


def test_list_json_has_drivers_and_ports(capsys):
    assert main(["devices", "list", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    schemes = {d["scheme"] for d in out["drivers"]}
    assert {"bota", "robotiq-ft300", "optoforce", "ati-serial", "ati-netft", "line",
            "mock"} <= schemes
    assert isinstance(out["serial_ports"], list) and isinstance(out["hid_devices"], list)
    assert main(["devices", "list"]) == 0
    text = capsys.readouterr().out
    assert "bota://" in text and ("Serial ports" in text)


def test_read_json_lines_and_counters_on_stderr(capsys):
    assert main(["devices", "read", "mock://constant?force=1,2,3", "--json", "--count", "5"]) == 0
    cap = capsys.readouterr()
    rows = [json.loads(line) for line in cap.out.splitlines()]
    assert len(rows) == 5
    for r in rows:
        assert r["force"] == [1.0, 2.0, 3.0] and r["torque"] == [0.0, 0.0, 0.0]
        assert r["valid"] is True and r["t"] >= 0
    assert "frames=" in cap.err.splitlines()[-1] and "dropped=0" in cap.err


def test_read_handle_shows_position_and_buttons(capsys):
    assert main(["devices", "read", "mock://handle?press_start=0&press_end=10", "--json",
                 "--count", "2"]) == 0
    r = json.loads(capsys.readouterr().out.splitlines()[0])
    assert len(r["position"]) == 3 and r["buttons"] == 1 and "velocity" in r


def test_read_text_and_seconds(capsys):
    assert main(["devices", "read", "mock://sine", "--seconds", "0.1"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) > 20 and " ok  F=[" in lines[0]


def test_udev_rules_shipped_match_and_cover_every_id(capsys):
    assert main(["devices", "udev"]) == 0
    text = capsys.readouterr().out
    shipped = (CONFIG_DIR / "udev" / "70-interact.rules").read_text()
    assert text == shipped
    for vid, pid in [("046d", "c626"), ("256f", "c635"), ("256f", "c652"), ("08f7", "0010"),
                     ("0403", "cb48"), ("04d8", "000a")]:
        assert f'ATTRS{{idVendor}}=="{vid}", ATTRS{{idProduct}}=="{pid}"' in shipped
    assert 'KERNEL=="hidraw*", ATTRS{idVendor}=="08f7"' in shipped
    # the haptic handles labs own: Touch and Force Dimension by vendor, the Inverse3's Teensy
    assert 'SUBSYSTEM=="tty", ATTRS{idVendor}=="2988", TAG' in shipped
    assert 'SUBSYSTEM=="usb", ATTRS{idVendor}=="1451", TAG' in shipped
    assert ('SUBSYSTEM=="tty", ATTRS{idVendor}=="16c0", ATTRS{idProduct}=="0483", TAG+="uaccess", '
            'MODE="0660", GROUP="dialout", ENV{ID_MM_DEVICE_IGNORE}="1"') in shipped


def _error(argv):
    p = subprocess.run(INTERACT + argv, capture_output=True, text=True, timeout=30)
    return p.returncode, p.stderr.strip().splitlines()


def test_port_absent_one_line_exit_2():
    rc, err = _error(["devices", "read", "bota:///dev/ttyUSB97"])
    assert rc == 2 and len(err) == 1
    assert err[0].startswith("interact: error: bota:///dev/ttyUSB97: port /dev/ttyUSB97 "
                             "not found")


def test_no_handshake_answer_one_line_exit_2():
    from devices.emulators.line import LineEmulator

    with LineEmulator(rate_hz=100) as emu:
        rc, err = _error(["devices", "read", f"optoforce://{emu.port}?timeout=0.3"])
    assert rc == 2 and len(err) == 1 and "no acknowledgement" in err[0]


@pytest.mark.skipif(shutil.which("setpriv") is None and os.geteuid() == 0,
                    reason="needs setpriv to drop root")
def test_permission_denied_names_the_fix():
    from devices.emulators.bota import BotaEmulator

    d = tempfile.mkdtemp(prefix="interact-perm-")
    os.chmod(d, 0o755)
    try:
        with BotaEmulator(link=os.path.join(d, "ttyS"), auto_stream=False) as emu:
            os.chmod(os.path.realpath(emu.port), 0o600)
            cmd = INTERACT + ["devices", "read", f"bota://{emu.port}"]
            if os.geteuid() == 0:  # root opens anything: run as nobody
                cmd = ["setpriv", "--reuid=65534", "--regid=65534", "--clear-groups"] + cmd
            p = subprocess.run(cmd, capture_output=True, text=True, timeout=30,
                               cwd=Path(__file__).resolve().parents[2])
    finally:
        shutil.rmtree(d, ignore_errors=True)
    err = p.stderr.strip().splitlines()
    assert p.returncode == 2 and len(err) == 1, p.stderr
    assert "permission denied on" in err[0] and "dialout" in err[0]
    assert "configs/udev/70-interact.rules" in err[0]


def test_emulate_prints_a_port_the_driver_reads():
    proc = subprocess.Popen(INTERACT + ["emulate", "bota", "--seconds", "20", "--rate", "500"],
                            stdout=subprocess.PIPE, text=True)
    try:
        first = proc.stdout.readline()
        url_line = proc.stdout.readline()
        assert first.startswith("bota emulator on ")
        url = url_line.split("interact devices read ", 1)[1].strip().strip("'")
        p = subprocess.run(INTERACT + ["devices", "read", url, "--json", "--count", "50"],
                           capture_output=True, text=True, timeout=30)
        rows = [json.loads(x) for x in p.stdout.splitlines()]
        assert p.returncode == 0 and len(rows) == 50 and all(r["valid"] for r in rows)
        assert "frames=" in p.stderr
    finally:
        proc.terminate()
        proc.wait(timeout=10)
    assert proc.returncode == 0


def test_emulate_rejects_bad_faults():
    rc, err = _error(["emulate", "robotiq-ft300", "--faults", "nan=0.1", "--seconds", "0"])
    assert rc == 2 and "cannot inject 'nan'" in err[-1]
    rc, err = _error(["emulate", "bota", "--faults", "wobble=1", "--seconds", "0"])
    assert rc == 2 and "unknown fault 'wobble'" in err[-1]


def test_bench_devices_json(capsys):
    assert main(["bench", "devices", "--json", "--frames", "2000"]) == 0
    out = json.loads(capsys.readouterr().out)
    protos = {r["protocol"] for r in out["results"]}
    assert {"bota", "robotiq-ft300", "optoforce-6axis", "ati-serial", "ati-netft",
            "line"} <= protos
    assert all(r["frames_per_s"] > 0 for r in out["results"])
