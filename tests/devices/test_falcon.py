"""Novint Falcon: kinematics, force mapping, firmware upload and the 1 kHz I/O loop — the real
driver through pyusb on an emulated FTDI chip + firmware (a pyusb backend)."""

from __future__ import annotations

import time

import numpy as np
import pytest

import devices
from devices import usbio
from devices.drivers import falcon_kinematics as kin
from devices.drivers.falcon import CENTER, FirmwareError, decode_frame, encode_frame
from devices.emulators.falcon import EmulatedFalcon, FalconBackend

WORKSPACE = np.stack(np.meshgrid(np.linspace(-0.05, 0.05, 21), np.linspace(-0.05, 0.05, 21),
                                 np.linspace(0.07, 0.15, 17), indexing="ij"), -1).reshape(-1, 3)


@pytest.fixture
def firmware(tmp_path):
    """A fake firmware file of random bytes (the real one is Novint's and never shipped)."""
    p = tmp_path / "falcon_firmware.bin"
    p.write_bytes(np.random.default_rng(5).integers(0, 256, 1000, dtype=np.uint8).tobytes())
    return p


def open_falcon(emu: EmulatedFalcon, query: str = ""):
    with usbio.using(FalconBackend([emu])):
        return devices.open("falcon://0" + (f"?{query}" if query else ""))


def wait_samples(dev, pred, timeout: float = 3.0) -> list:
    out: list = []
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        out += dev.poll()
        if out and pred(out):
            break
        time.sleep(0.005)
    return out


# --- kinematics ------------------------------------------------------------------------
def test_forward_and_inverse_agree_over_the_workspace():
    theta, ok = kin.inverse(WORKSPACE)
    assert ok.all()
    p, converged = kin.forward(theta)  # from libnifalcon's start (0, 0, 0.08)
    assert converged.all()
    assert np.linalg.norm(p - WORKSPACE, axis=1).max() < 1e-4  # 0.1 mm (it is ~1e-11 m)
    # through whole encoder counts, as the device reports them: still within 0.1 mm
    enc = np.round(kin.angle_to_encoder(theta))
    p_enc, conv_enc = kin.forward(kin.encoder_to_angle(enc))
    assert conv_enc.all() and np.linalg.norm(p_enc - WORKSPACE, axis=1).max() < 1e-4


def test_encoder_angle_conversion_is_the_documented_one():
    # theta_deg = (0.01425 pi / (320 * 4) * enc) / (pi * 0.110 / 360) + 35
    for enc in (-1000, 0, 517, 2000):
        expected = (0.01425 * np.pi / 1280 * enc) / (np.pi * 0.110 / 360) + 35
        assert np.degrees(kin.encoder_to_angle(enc)) == pytest.approx(expected)


def test_jacobian_matches_finite_differences():
    rng = np.random.default_rng(1)
    for p in WORKSPACE[rng.choice(len(WORKSPACE), 20, replace=False)]:
        h = 1e-7
        numeric = np.stack([(kin.inverse(p + h * e)[0] - kin.inverse(p - h * e)[0]) / (2 * h)
                            for e in np.eye(3)], axis=-1)
        assert np.allclose(kin.angle_jacobian(p), numeric, rtol=1e-5, atol=1e-4)


def test_torques_are_jt_f_by_virtual_work():
    rng = np.random.default_rng(2)
    for p in WORKSPACE[rng.choice(len(WORKSPACE), 20, replace=False)]:
        force = rng.normal(0, 3, 3)
        tau = kin.joint_torques(p, force)
        dp = rng.normal(0, 1e-6, 3)
        dtheta = kin.inverse(p + dp)[0] - kin.inverse(p)[0]
        assert tau @ dtheta == pytest.approx(force @ dp, rel=1e-3, abs=1e-12)


def test_motor_command_signs_and_saturation_match_jt_f():
    p = np.array([0.01, -0.02, 0.12])
    force = np.array([1.0, -2.0, 3.0])
    tau = kin.joint_torques(p, force)
    cmd = kin.motor_commands(p, force)
    assert np.array_equal(cmd, np.round(-10_000 * tau).astype(np.int16))  # unsaturated
    assert np.array_equal(np.sign(cmd), -np.sign(tau))
    big = kin.motor_commands(p, 200 * force)  # saturates: scaled as a whole, direction kept
    assert np.abs(big).max() == 32767
    assert np.allclose(big / np.abs(big).max(), cmd / np.abs(cmd).max(), atol=1e-3)
    limited = kin.motor_commands(p, force, max_torque=0.05)
    assert np.abs(limited).max() == 500
    assert np.allclose(limited / 500.0, -tau / np.abs(tau).max(), atol=2e-3)


def test_frame_codec_is_the_documented_nibble_encoding():
    frame = encode_frame(np.array([1, -2, 0x1234]), 0x8 | 0x1)
    assert frame == b"<" + bytes([0x42, 0x41, 0x41, 0x41, 0x4F, 0x50, 0x50, 0x50,
                                  0x45, 0x44, 0x43, 0x42, 0x4A, 0x41]) + b">"
    values, byte13 = decode_frame(frame)
    assert values.tolist() == [1, -2, 0x1234] and byte13 == 9
    assert decode_frame(frame[:15] + b"?") is None
    assert decode_frame(b"<" + bytes([0x30] * 14) + b">") is None


# --- firmware ----------------------------------------------------------------------------
def test_upload_handshake_through_the_emulated_backend(firmware):
    emu = EmulatedFalcon()
    with open_falcon(emu, f"firmware={firmware}") as dev:
        assert dev.info.firmware == "uploaded falcon_firmware.bin (1000 bytes)"
        assert dev.info.serial == "FALCONEMU"
        assert bytes(emu.received_firmware) == firmware.read_bytes()
        assert emu.mode == "running" and emu.latency_ms == 1 and emu.baud == 0x0002
        log = emu.control_log
        seq = [(0, 1), (0, 2), (9, 16), (3, 0x4138), (4, 8), (2, 0), (1, 0x0200), (1, 0x0100),
               (1, 0x0101), (1, 0x0100), (3, 0x15), (9, 1), (3, 0x0002), (0, 1), (0, 2)]
        pairs = [(r, v) for r, v, _ in log]
        start = pairs.index((9, 16)) - 2
        assert pairs[start:start + len(seq)] == seq
        assert wait_samples(dev, lambda s: s[-1].valid)


def test_loader_retries_are_followed(firmware):
    emu = EmulatedFalcon()
    emu.loader_retries = 3
    with open_falcon(emu, f"firmware={firmware}") as dev:
        assert dev.info.firmware.startswith("uploaded")
    emu = EmulatedFalcon()
    emu.loader_retries = 30
    with pytest.raises(FirmwareError, match="boot loader did not answer 0A 43 0D"):
        open_falcon(emu, f"firmware={firmware}&loader_retries=5")


def test_chunk_echo_mismatch_is_a_clear_error(firmware):
    emu = EmulatedFalcon()
    emu.bad_echo_chunk = 3
    with pytest.raises(FirmwareError) as e:
        open_falcon(emu, f"firmware={firmware}")
    msg = str(e.value)
    assert "chunk 3 (bytes 186-247) came back wrong at byte 217" in msg and "\n" not in msg


def test_firmware_missing_file_missing_and_rejected(firmware, tmp_path):
    with pytest.raises(FirmwareError, match=r"no firmware loaded; give \?firmware=PATH"):
        open_falcon(EmulatedFalcon())
    with pytest.raises(FirmwareError, match="nope.bin: No such file"):
        open_falcon(EmulatedFalcon(), f"firmware={tmp_path / 'nope.bin'}")
    with pytest.raises(FirmwareError, match="does not answer.*rejected"):
        open_falcon(EmulatedFalcon(firmware_size=4096), f"firmware={firmware}")


def test_a_running_firmware_is_not_uploaded_again(firmware):
    emu = EmulatedFalcon(preloaded=True)
    with open_falcon(emu, f"firmware={firmware}") as dev:
        assert dev.info.firmware == "running (already loaded)"
        assert not emu.received_firmware and (3, 0x4138, 0) not in emu.control_log


def test_absent_and_permission_denied():
    with usbio.using(FalconBackend([EmulatedFalcon()])), \
            pytest.raises(devices.DeviceNotFound, match="no Novint Falcon #1 .found 1"):
        devices.open("falcon://1")
    emu = EmulatedFalcon(preloaded=True)
    emu.locked = True
    with pytest.raises(devices.DevicePermissionError, match="70-interact.rules"):
        open_falcon(emu)


# --- the I/O loop ------------------------------------------------------------------------
def test_homing_buttons_leds_and_position():
    emu = EmulatedFalcon(preloaded=True, hand=(0.01, 0.02, 0.12), home_frames=20)
    emu.buttons = 0b0101
    with open_falcon(emu) as dev:
        got = wait_samples(dev, lambda s: sum(x.valid for x in s) >= 30)
    assert not got[0].valid and got[0].extras["invalid"] == "not homed"
    assert emu.commands[0][2] == 0  # the driver's "is a firmware running?" probe
    assert emu.commands[2][2] == 0x1 | 0x8  # the loop: homing bit, red LED
    assert emu.commands[-1][2] == 0x2  # homed: green, homing bit off
    good = [s for s in got if s.valid]
    assert good[-1].buttons == 5 and good[-1].extras["homed"] == 7
    # the position is the emulated end effector, in the device frame (centre removed)
    assert np.allclose(good[-1].position, np.array([0.01, 0.02, 0.12]) - CENTER, atol=1e-4)
    assert np.linalg.norm(good[-1].velocity) < 0.05


def test_force_command_moves_the_grip_the_way_it_points():
    emu = EmulatedFalcon(preloaded=True, home_frames=1)
    with open_falcon(emu) as dev:
        wait_samples(dev, lambda s: s[-1].valid)
        dev.set_force([0.0, 0.0, 3.0])  # toward the user
        got = wait_samples(dev, lambda s: len(s) > 300)
        cmds = np.array(emu.commands[-1][1])
        sent = dev.set_force([50.0, 0.0, 0.0])  # beyond the Falcon's 8.9 N: clamped
    assert np.allclose(sent, [8.9, 0.0, 0.0])
    last = got[-1]
    assert np.allclose(last.force_command, [0, 0, 3.0])
    assert last.position[2] == pytest.approx(3.0 / emu.hand_stiffness, rel=0.1)
    tau = kin.joint_torques(emu.p, np.array([0.0, 0.0, 3.0]))
    assert np.array_equal(np.sign(cmds), -np.sign(tau))


def test_unplug_zeroes_the_force_first_then_reports_the_disconnect(firmware):
    emu = EmulatedFalcon(preloaded=True, home_frames=1)
    with open_falcon(emu, f"firmware={firmware}&silence=0.1") as dev:
        wait_samples(dev, lambda s: s[-1].valid)
        dev.set_force([2.0, 0.0, 0.0])
        wait_samples(dev, lambda s: any(c[1] != (0, 0, 0) for c in emu.commands[-3:]))
        emu.frozen = True  # stops answering, as a Falcon whose power brick was pulled
        events = []
        deadline = time.monotonic() + 3
        while not any(e.kind == "disconnected" for e in events) and time.monotonic() < deadline:
            events += dev.poll_events()
            time.sleep(0.01)
        lost = next(e for e in events if e.kind == "disconnected")
        t_zero = next(t for t, c, _ in reversed(emu.commands) if c == (0, 0, 0))
        t_last_push = max(t for t, c, _ in emu.commands if c != (0, 0, 0))
        assert t_last_push < t_zero < lost.t_ns
        assert not dev._force.any()
        # a real unplug: the power cycle needs the firmware again, the driver uploads it
        emu.unplug()
        emu.frozen = False
        time.sleep(0.05)
        emu.plug()
        deadline = time.monotonic() + 5
        while not any(e.kind == "reconnected" for e in events) and time.monotonic() < deadline:
            events += dev.poll_events()
            time.sleep(0.02)
        assert any(e.kind == "reconnected" for e in events)
        assert bytes(emu.received_firmware) == firmware.read_bytes()


def test_emulate_option_runs_without_hardware():
    with devices.open("falcon://?emulate=1") as dev:
        got = wait_samples(dev, lambda s: sum(x.valid for x in s) > 5)
        assert dev.info.spec.max_force == pytest.approx(8.9)
    assert got[-1].valid and got[-1].kind == "handle"


def _cli(*args: str):
    import subprocess
    import sys
    from pathlib import Path

    return subprocess.run([sys.executable, "-m", "interact", *args], capture_output=True,
                          text=True, timeout=60, cwd=Path(__file__).resolve().parents[2])


def test_cli_reads_the_emulated_falcon_and_errors_are_one_line(tmp_path):
    import json

    r = _cli("devices", "read", "falcon://?emulate=1", "--json", "--count", "60")
    assert r.returncode == 0, r.stderr
    rows = [json.loads(line) for line in r.stdout.splitlines()]
    assert len(rows) == 60 and rows[-1]["valid"] and not rows[0]["valid"]  # homed on the way
    assert {"t", "position", "buttons", "valid", "velocity", "force_command"} <= set(rows[-1])
    r = _cli("devices", "read", f"falcon://?emulate=1&firmware={tmp_path / 'none.bin'}")
    assert r.returncode == 2 and r.stderr.count("\n") == 1
    assert r.stderr.startswith("interact: error: ") and "none.bin" in r.stderr
