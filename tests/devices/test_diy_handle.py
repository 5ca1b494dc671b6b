"""DIY handle: the open protocol (framing, CRC, sequence numbers, handshake), the real driver
against the emulated board on a pty, and against the shipped Arduino sketch itself, compiled
for this machine behind a small Arduino stand-in."""

from __future__ import annotations

import binascii
import os
import shutil
import struct
import subprocess
import sys
import threading
import time
import tty
from pathlib import Path

import numpy as np
import pytest

import devices
from devices.drivers.diy_handle import (
    FORCE,
    HELLO,
    STATE,
    FrameParser,
    crc16_ccitt,
    encode_frame,
    state_payload,
)
from devices.emulators import EMULATORS
from devices.emulators.base import Faults
from devices.emulators.diy_handle import DIYHandleEmulator

ROOT = Path(__file__).resolve().parents[2]
SKETCH = ROOT / "devices" / "firmware" / "diy_handle" / "diy_handle.ino"
HOST = Path(__file__).parent / "arduino_host"


def events_until(dev, kind: str, timeout: float = 3.0) -> list:
    seen: list = []
    deadline = time.monotonic() + timeout
    while not any(e.kind == kind for e in seen) and time.monotonic() < deadline:
        seen += dev.poll_events()
        dev.poll()
        time.sleep(0.01)
    return seen


# --- the protocol ----------------------------------------------------------------------
def test_crc_and_documented_example_frames():
    assert crc16_ccitt(b"123456789") == 0x29B1
    assert crc16_ccitt(b"123456789") == binascii.crc_hqx(b"123456789", 0xFFFF)
    assert encode_frame(HELLO, 0, bytes([1, 0])) == bytes.fromhex("a5 02 01 00 01 00 0a 10")
    assert encode_frame(FORCE, 7, struct.pack("<f", 1.5)) == bytes.fromhex(
        "a5 04 10 07 00 00 c0 3f b0 9c")
    doc = (ROOT / "docs" / "diy-handle.md").read_text()
    assert "A5 02 01 00 01 00 0A 10" in doc and "A5 04 10 07 00 00 C0 3F B0 9C" in doc


def test_parser_resyncs_and_counts_each_bad_frame_once():
    rng = np.random.default_rng(3)
    frames = [encode_frame(STATE, k, state_payload(k, np.array([0.01 * k]), np.zeros(1), 0, 0))
              for k in range(20)]
    bad = bytearray(frames[5])
    bad[7] ^= 0x40
    garbage = bytes([0xA5, 0x03, 0x99]) + rng.integers(0, 256, 7, dtype=np.uint8).tobytes()
    stream = b"".join(frames[:5]) + bytes(bad) + b"".join(frames[6:10]) + garbage \
        + b"".join(frames[10:])
    p = FrameParser()
    got = []
    for k in range(0, len(stream), 3):  # byte trickle: frames split anywhere
        got += p.feed(stream[k:k + 3])
    assert [f.seq for f in got] == [k for k in range(20) if k != 5]
    assert p.checksum_errors == 1 + (garbage[1] <= 64)  # a false sync that fails its CRC
    assert p.resyncs >= 1


# --- driver and emulated board ---------------------------------------------------------
def test_driver_and_emulated_board_agree_on_every_frame(kit):
    with DIYHandleEmulator(dof=3, hand="sine", amplitude=0.01, buttons=0b101) as emu, \
            devices.open(f"diy-handle://{emu.port}?rate=250") as dev:
        assert dev.info.model == "diy-handle emulator" and dev.info.rate_hz == 250.0
        assert dev.info.spec.max_force == pytest.approx(4.0)
        got = kit.poll_n(dev, 60)
    assert len(got) >= 60
    for s, payload in zip(got, emu.sent, strict=False):
        t_us, = struct.unpack_from("<I", payload, 0)
        pos = struct.unpack_from("<3f", payload, 4)
        vel = struct.unpack_from("<3f", payload, 16)
        assert s.t_device == pytest.approx(t_us * 1e-6)
        assert s.position.tolist() == list(pos) and s.velocity.tolist() == list(vel)
        assert s.buttons == 0b101 and s.valid
    # the first frame after START is there, nothing lost, nothing stale
    assert dev.counters.frames >= len(got) and dev.counters.lost == 0 and dev.stale == 0


def test_bad_crc_and_stale_sequence_are_dropped_and_counted(kit):
    emu = DIYHandleEmulator(auto_stream=False)
    with emu, devices.open(f"diy-handle://{emu.port}") as dev:
        pieces = emu.script(["good", "good"])
        stale = emu.stale_frame()
        pieces += [stale] + emu.script(["bad_checksum", "good", "good"]) + [stale]
        pieces += emu.script(["truncate", "good"])
        emu.write_raw(pieces)
        got = kit.poll_n(dev, 5)
        time.sleep(0.05)
        got += dev.poll()
    assert len(got) == 5
    seqs = [struct.unpack_from("<I", p, 0)[0] * 1e-6 for p in emu.sent]
    assert [s.t_device for s in got] == pytest.approx([seqs[i] for i in (0, 1, 3, 4, 6)])
    assert dev.counters.checksum_errors == 2  # the bad CRC, and the truncated frame's CRC
    assert dev.stale == 2
    assert dev.counters.lost == 2  # the bad-CRC and the truncated frames' numbers


def test_faults_from_the_board_are_invalid_samples(kit):
    faults = Faults(status=0.05, nan=0.05)
    with DIYHandleEmulator(faults=faults, seed=4) as emu, \
            devices.open(f"diy-handle://{emu.port}?rate=500") as dev:
        got = kit.poll_n(dev, 200)
    got += dev.poll()  # what arrived before close
    bad = [s for s in got if not s.valid]
    assert bad and all(s.position.tolist() == [0.0, 0.0, 0.0] for s in bad)
    reasons = {s.extras["invalid"] for s in bad}
    assert reasons <= {"flagged by device", "not finite"}
    assert len(bad) == dev.counters.invalid


def test_force_reaches_the_board_clamped_and_nan_safe(kit):
    with DIYHandleEmulator(dof=2, max_force=3.0) as emu, \
            devices.open(f"diy-handle://{emu.port}?rate=200") as dev:
        kit.poll_n(dev, 2)
        assert dev.info.spec.max_force == pytest.approx(3.0)  # from the board's HELLO_REPLY
        assert np.allclose(dev.set_force([1.0, -0.5, 0.0]), [1.0, -0.5, 0.0])
        sent = dev.set_force([6.0, 0.0, 0.0])
        dev.set_force([float("nan"), 1.0, 0.0])
        time.sleep(0.05)
    assert np.allclose(sent, [3.0, 0.0, 0.0])
    forces = [f for _, f in emu.forces]
    assert forces[0] == pytest.approx((1.0, -0.5)) and forces[1] == pytest.approx((3.0, 0.0))
    assert forces[2] == (0.0, 0.0)  # NaN never goes out
    assert emu.stale_forces == 0


def test_version_mismatch_is_one_clear_error():
    with DIYHandleEmulator(version=(2, 0)) as emu, pytest.raises(devices.HandshakeError) as e:
        devices.open(f"diy-handle://{emu.port}?timeout=0.3")
    assert "protocol 2.0, this driver 1.0" in str(e.value) and "\n" not in str(e.value)


def test_a_hung_board_gets_zero_force_first_then_the_disconnect_is_reported(kit):
    with DIYHandleEmulator() as emu, \
            devices.open(f"diy-handle://{emu.port}?rate=200&silence=0.2") as dev:
        kit.poll_n(dev, 3)
        written: list[tuple[int, bytes]] = []
        real_write = dev.transport.write

        def spy(data: bytes) -> None:  # records when the driver wrote what, then writes it
            written.append((time.perf_counter_ns(), data))
            real_write(data)

        dev.transport.write = spy
        dev.set_force([2.0, 0, 0])
        time.sleep(0.02)
        emu.frozen = True  # the board hangs; the port stays open
        events = events_until(dev, "disconnected")
        lost = next(e for e in events if e.kind == "disconnected")
        forces = [(t, struct.unpack_from("<f", f.payload)[0]) for t, data in written
                  for f in FrameParser().feed(data) if f.kind == FORCE]
        assert forces[0][1] == 2.0 and forces[-1][1] == 0.0
        assert forces[-1][0] < lost.t_ns  # zero went out before the disconnect was reported
        time.sleep(0.05)
        assert emu.forces[-1][1] == (0.0,)  # and the board got it
        emu.frozen = False  # the board comes back: a new handshake, streaming again
        assert any(e.kind == "reconnected" for e in events_until(dev, "reconnected"))
        assert kit.poll_n(dev, 3)


def test_unplugged_port_disconnects_and_reconnects(kit):
    with DIYHandleEmulator() as emu, devices.open(f"diy-handle://{emu.port}?rate=200") as dev:
        kit.poll_n(dev, 3)
        emu.hang_up()
        assert any(e.kind == "disconnected" for e in events_until(dev, "disconnected"))
        emu.restart()
        assert any(e.kind == "reconnected" for e in events_until(dev, "reconnected"))
        assert kit.poll_n(dev, 3)


# --- the CLI ---------------------------------------------------------------------------
def run_cli(*args: str, timeout: float = 30) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "interact", *args], capture_output=True,
                          text=True, timeout=timeout, cwd=ROOT)


def test_cli_lists_the_emulator_and_reads_a_handle_as_json():
    import json

    assert "diy-handle" in EMULATORS
    with DIYHandleEmulator(buttons=1) as emu:
        r = run_cli("devices", "read", f"diy-handle://{emu.port}", "--json", "--count", "3")
    assert r.returncode == 0, r.stderr
    rows = [json.loads(line) for line in r.stdout.splitlines()]
    assert len(rows) == 3
    for row in rows:
        assert {"t", "position", "buttons", "valid", "velocity", "force_command"} <= set(row)
        assert len(row["position"]) == 3 and row["buttons"] == 1 and row["valid"]
    r = run_cli("emulate", "diy-handle", "--seconds", "0.2")
    assert r.returncode == 0 and "diy-handle emulator on" in r.stdout


def test_cli_errors_are_one_line():
    r = run_cli("devices", "read", "diy-handle:///dev/does-not-exist")
    assert r.returncode != 0 and r.stderr.count("\n") == 1 and "not found" in r.stderr


# --- the shipped Arduino sketch --------------------------------------------------------
@pytest.fixture(scope="module")
def board_binary(tmp_path_factory):
    cxx = shutil.which("g++")
    if cxx is None:
        pytest.skip("g++ not installed: the sketch is not compiled here")
    out = tmp_path_factory.mktemp("sketch") / "board"
    subprocess.run([cxx, "-std=c++17", "-Wall", "-Wextra", "-Werror", "-O1", "-I", str(HOST),
                    "-x", "c++", str(SKETCH), "-x", "none", str(HOST / "host_main.cpp"),
                    "-o", str(out)], check=True, capture_output=True, timeout=120)
    return out


def test_the_arduino_sketch_speaks_the_protocol(board_binary, kit):
    master, slave = os.openpty()
    tty.setraw(master)
    tty.setraw(slave)
    proc = subprocess.Popen([str(board_binary), str(master)], pass_fds=[master],
                            stderr=subprocess.PIPE, text=True, env={"PRESSED": "1"})
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(proc.stderr), daemon=True)
    reader.start()
    try:
        with devices.open(f"diy-handle://{os.ttyname(slave)}?rate=200") as dev:
            assert dev.info.model == "Hapkit (diy-handle sketch)"
            assert dev.info.rate_hz == 200.0 and dev.info.spec.max_force == pytest.approx(4.0)
            got = kit.poll_n(dev, 20)
            dev.set_force([2.0, 0, 0])
            time.sleep(0.03)
            dev.set_force([-1.0, 0, 0])
            time.sleep(0.3)  # no more FORCE frames: the sketch's watchdog turns it off
            got += dev.poll()
    finally:
        proc.kill()
        proc.wait()
        os.close(master)
        os.close(slave)
        reader.join(timeout=2)
    assert len(got) >= 20 and all(s.valid and s.buttons == 1 for s in got)
    counts = np.array([s.position[0] for s in got]) / 1e-4  # A0 - 512 counts x 0.1 mm
    assert np.allclose(counts, np.round(counts), atol=1e-3) and np.abs(counts).max() <= 100
    assert got[-1].extras["watchdog"]
    assert dev.counters.checksum_errors == 0 and dev.stale == 0 and dev.counters.lost == 0
    # 2 N of 4 N at full duty -> duty 128 forward; -1 N -> 64 backward; then off
    pwm = [line.strip() for line in lines if line.startswith(("pwm 5", "dir 8"))]
    i = pwm.index("pwm 5 128")
    assert pwm[i - 1] == "dir 8 1" or "dir 8 0" not in pwm[:i]
    assert pwm[i + 1:i + 3] == ["dir 8 0", "pwm 5 64"]
    assert "pwm 5 0" in pwm[i + 3:]
