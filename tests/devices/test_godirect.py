"""Go Direct (GDX-FOR): exact command bytes, multi-report frames, rejected replies, channel
choice by description and units, streaming — the real driver over an emulated sensor
behind a fake hidapi."""

from __future__ import annotations

import struct
import time

import numpy as np
import pytest

import devices
from devices import hidio
from devices.drivers.godirect import (
    CMD_DEVICE_INFO,
    CMD_GET_STATUS,
    CMD_INIT,
    CMD_SENSOR_INFO,
    CMD_SET_PERIOD,
    CMD_START,
    INIT_PARAMS,
    FrameAssembler,
    GoDirectInfo,
    checksum,
    command_frame,
    frame_to_reports,
    parse_measurement,
)
from devices.emulators.godirect import GDX_FOR_SENSORS, GDXForEmulator
from devices.emulators.hidfake import FakeHidApi

INIT_BYTES = bytes.fromhex("58 19 FE 3F 1A A5 4A 06 49 07 48 08 47 09 46 0A 45 0B 44 0C 43 0D "
                           "42 0E 41")


def open_emulated(emu: GDXForEmulator, query: str = ""):
    with hidio.using(FakeHidApi([emu])):
        return devices.open("godirect://" + (f"?{query}" if query else ""))


def test_frames_and_checksum_match_the_documented_bytes():
    assert command_frame(CMD_INIT, INIT_PARAMS, 0xFE) == INIT_BYTES
    assert command_frame(CMD_GET_STATUS, b"", 0xFE) == bytes.fromhex("58 05 FE 6B 10")
    assert checksum(INIT_BYTES) == 0x3F
    reports = frame_to_reports(INIT_BYTES, host=True)
    assert reports == [b"\x00\x19" + INIT_BYTES + bytes(64 - 26)]


def test_driver_sends_init_byte_for_byte_then_the_set_up():
    emu = GDXForEmulator()
    with open_emulated(emu) as dev:
        assert emu.written[0] == b"\x00\x19" + INIT_BYTES + bytes(38)
        assert emu.commands[0] == INIT_BYTES
        cmds = [c[4] for c in emu.commands]
        counters = [c[2] for c in emu.commands]
        assert cmds[:3] == [CMD_INIT, CMD_GET_STATUS, CMD_DEVICE_INFO]
        assert cmds.count(CMD_SENSOR_INFO) == len(GDX_FOR_SENSORS)
        assert cmds[-2:] == [CMD_SET_PERIOD, CMD_START]
        # the rolling counter: 0xFE for INIT, then one less for every command
        assert counters == [(0xFE - i) & 0xFF for i in range(len(counters))]
        assert emu.bad_commands == 0
        assert dev.info.serial == "0F1000EMU" and dev.info.model == "GDX-FOR 0F1000EMU"
        assert dev.info.rate_hz == pytest.approx(100.0)
        # START carries the mask of the chosen channels: force and the three accelerations
        start = emu.commands[-1]
        assert start[5:7] == b"\xff\x01" and struct.unpack_from("<I", start, 7)[0] == 0b11110


def test_device_info_over_three_reports_is_reassembled():
    emu = GDXForEmulator(serial="0F1234567")
    payload = emu.device_info()
    reply = bytearray([0x98, 6 + len(payload), 0, 0, CMD_DEVICE_INFO, 0xFC]) + payload
    reply[3] = checksum(reply)
    assert len(reply) == 158
    reports = frame_to_reports(bytes(reply), host=False)
    assert [r[0] for r in reports] == [63, 63, 32] and all(len(r) == 64 for r in reports)
    asm = FrameAssembler()
    assert asm.feed(reports[0]) == [] and asm.feed(reports[1]) == []
    (frame,) = asm.feed(reports[2])
    assert frame == bytes(reply)
    info = GoDirectInfo.parse(frame[6:])
    assert (info.order_code, info.serial, info.name) == ("GDX-FOR", "0F1234567",
                                                          "GDX-FOR 0F1234567")
    assert info.firmware == "1.9.42"
    # and the driver does the same on the wire
    with open_emulated(GDXForEmulator(serial="0F1234567")) as dev:
        assert dev.device_info == info


@pytest.mark.parametrize("fault", ["checksum", "counter", "command"])
def test_a_bad_reply_is_rejected(fault):
    emu = GDXForEmulator()
    emu.faults[CMD_GET_STATUS] = fault
    with pytest.raises(devices.HandshakeError) as e:
        open_emulated(emu, "timeout=0.2")
    msg = str(e.value)
    assert "no valid reply to GET_STATUS (counter 0xFD)" in msg
    assert f"1 with a wrong {fault}" in msg and "\n" not in msg


def test_a_stale_reply_is_skipped_and_the_right_one_taken():
    emu = GDXForEmulator()
    emu.faults[CMD_DEVICE_INFO] = "stale"
    with open_emulated(emu) as dev:
        assert dev.rejected["counter"] == 1
        assert dev.device_info.serial == "0F1000EMU"


def test_force_channel_is_found_by_description_and_units(kit):
    sensors = {1: ("X-axis acceleration", "m/s²", -160.0, 160.0, 10_000),
               2: ("Force", "lb", -10.0, 10.0, 10_000),  # not newtons: not taken
               3: ("Z-axis acceleration", "m/s²", -160.0, 160.0, 10_000),
               6: ("Force", "N", -50.0, 50.0, 10_000),
               7: ("Y-axis acceleration", "m/s²", -160.0, 160.0, 10_000)}
    emu = GDXForEmulator(sensors=sensors, signal=lambda n, t: n + t)
    with open_emulated(emu, "rate=500") as dev:
        assert dev._force_no == 6 and dev._accel_no == {1: 0, 3: 2, 7: 1}
        got = kit.poll_n(dev, 5)
    assert emu.mask == (1 << 1) | (1 << 3) | (1 << 6) | (1 << 7)
    first = got[0]
    assert first.valid and first.force[0] == pytest.approx(6.0)
    assert first.force[1:].tolist() == [0.0, 0.0]
    assert first.extras["acceleration"] == pytest.approx([1.0, 7.0, 3.0])


def test_no_force_channel_is_one_clear_error():
    emu = GDXForEmulator(sensors={2: ("X-axis acceleration", "m/s²", -1.0, 1.0, 10_000)})
    with pytest.raises(devices.HandshakeError, match=r"no force channel .* 2: X-axis acc"):
        open_emulated(emu)


def test_stream_decodes_exactly_and_bad_frames_are_dropped(kit):
    emu = GDXForEmulator(samples_per_frame=4)
    with open_emulated(emu, "rate=1000") as dev:
        assert emu.period_us == 1000
        got = kit.poll_n(dev, 40)
        emu.inject_bad_measurement(2)
        got += kit.poll_n(dev, 60)
        time.sleep(0.02)
        got += dev.poll()
        dev_counters = dev.counters.as_dict()
    sent = np.array(emu.sent_values)
    n = len(got)
    assert n >= 100
    forces = np.array([s.force[0] for s in got])
    acc = np.array([s.extras["acceleration"] for s in got])
    assert np.array_equal(forces, sent[:n, 0])  # float32-exact
    assert np.array_equal(acc, sent[:n, 1:4])
    assert dev_counters["checksum_errors"] == 2
    assert [s.t_device for s in got[:3]] == pytest.approx([0.0, 0.001, 0.002])
    assert all(s.valid for s in got)


def test_wide_and_single_channel_frames():
    values = [1.5, -2.25, 3.0, 4.0]
    wide = bytes([0x20, 0, 0, 0, 0x07]) + struct.pack("<I", (1 << 17) | (1 << 20)) + bytes(
        [2, 0]) + struct.pack("<4f", *values)
    numbers, vals = parse_measurement(wide, [])
    assert numbers == [17, 20] and vals.tolist() == [[1.5, -2.25], [3.0, 4.0]]
    single = bytes([0x20, 0, 0, 0, 0x09, 0, 5, 2]) + struct.pack("<2i", -7, 9)
    numbers, vals = parse_measurement(single, [])
    assert numbers == [5] and vals.tolist() == [[-7.0], [9.0]]


def test_silence_is_a_disconnect_and_the_sensor_comes_back(kit):
    emu = GDXForEmulator()
    with open_emulated(emu, "silence=0.2&rate=200") as dev:
        assert kit.poll_n(dev, 3)
        emu.muted = True
        kinds: list[str] = []
        deadline = time.monotonic() + 3
        while "disconnected" not in kinds and time.monotonic() < deadline:
            kinds += [e.kind for e in dev.poll_events()]
            time.sleep(0.01)
        emu.muted = False
        while "reconnected" not in kinds and time.monotonic() < deadline:
            kinds += [e.kind for e in dev.poll_events()]
            time.sleep(0.01)
        assert kit.poll_n(dev, 3)
    assert kinds[-2:] == ["disconnected", "reconnected"]


def test_rate_outside_the_sensor_range_and_absent_sensor():
    with pytest.raises(devices.DeviceOptionError, match="rate=5000"):
        open_emulated(GDXForEmulator(), "rate=5000")
    with hidio.using(FakeHidApi([])), pytest.raises(devices.DeviceNotFound,
                                                    match="no Go Direct sensor"):
        devices.open("godirect://0F999")


def test_emulate_option_needs_no_hardware():
    with devices.open("godirect://?emulate=1&accel=0") as dev:
        s = dev.read(timeout=2.0)
        assert s is not None and s.valid and "acceleration" not in s.extras
        assert s.force[0] == pytest.approx(4.0)
