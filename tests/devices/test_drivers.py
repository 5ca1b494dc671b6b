"""Every driver against its emulator on the real path (a pty, or loopback UDP): exact
decoding, fault streams with matching counters, invalid values, handshake errors."""

import random

import numpy as np
import pytest

import devices

DECODABLE = {"good", "status", "nan", "range"}  # kinds that produce a sample


def script_kinds(faults, n_good, n_each, seed):
    """A sequence that starts clean and has each fault n_each times, always followed by a
    good frame, so every fault is a separate event on the wire."""
    rng = random.Random(seed)
    events = [k for k in faults for _ in range(n_each)]
    rng.shuffle(events)
    slots = sorted(rng.sample(range(1, n_good), len(events)))
    kinds, e = [], 0
    for g in range(n_good):
        while e < len(events) and slots[e] == g:
            kinds.append(events[e])
            e += 1
        kinds.append("good")
    return kinds


def expected_counters(kinds):
    n = {k: kinds.count(k) for k in set(kinds)}
    return {
        "frames": sum(n.get(k, 0) for k in DECODABLE),
        "checksum_errors": n.get("bad_checksum", 0),
        "resyncs": n.get("garbage", 0) + n.get("truncate", 0),
        "invalid": n.get("status", 0) + n.get("nan", 0) + n.get("range", 0),
    }


def run_script(kit, name, kinds, chunk=None, pause=0.0, seed=1):
    make, query, expect, _faults = kit.PROTOCOLS[name]
    with make(auto_stream=False, seed=seed) as emu:
        # a queue that holds a whole burst: the test polls only after sending
        with devices.open(kit.url_for(emu, query), spec=kit.SPEC, queue=100_000) as dev:
            kit.collect(dev, lambda s: False, timeout=0.05)  # anything from the handshake
            base = dict(dev.counters.as_dict())
            i0 = emu.frame_index
            indices, i = [], i0
            for k in kinds:
                if k == "garbage":
                    continue
                if k in DECODABLE:
                    indices.append((i, k))
                i += 1
            want = expected_counters(kinds)
            kit.send(emu, emu.script(kinds), chunk=chunk, pause=pause)
            got = kit.collect(dev, lambda s: len(s) >= want["frames"])
            counts = {k: dev.counters.as_dict()[k] - base[k] for k in want}
            return emu, dev, got, indices, want, counts, expect


def test_clean_stream_decodes_exactly(kit, protocol):
    kinds = ["good"] * 300
    emu, dev, got, indices, want, counts, expect = run_script(kit, protocol, kinds)
    assert counts == want
    assert len(got) == 300 and all(s.valid for s in got)
    for s, (i, _k) in zip(got, indices, strict=True):
        w = np.concatenate([s.force, s.torque])
        if protocol == "bota":  # float32-exact
            assert np.array_equal(w, expect(emu, i))
        else:  # the documented scaling
            np.testing.assert_allclose(w, expect(emu, i), rtol=0, atol=1e-9)
    assert [s.seq for s in got] == sorted(s.seq for s in got)
    assert dev.info.port and dev.info.driver == dev.scheme


def test_faults_counted_and_never_passed_on(kit, protocol):
    faults = kit.PROTOCOLS[protocol][3]
    kinds = script_kinds(faults, n_good=1500, n_each=15, seed=5)
    emu, dev, got, indices, want, counts, expect = run_script(kit, protocol, kinds)
    assert counts == want, (counts, want)
    assert len(got) == want["frames"]
    for s, (i, k) in zip(got, indices, strict=True):
        w = np.concatenate([s.force, s.torque])
        if k == "good":
            assert s.valid
            np.testing.assert_allclose(w, expect(emu, i), rtol=0, atol=1e-9)
        else:  # status-flagged, NaN/inf, beyond range: flagged, zero force, raw kept
            assert not s.valid and s.extras["invalid"]
            assert np.all(w == 0.0)
            assert "raw" in s.extras
    if protocol.startswith("optoforce") or protocol == "ati-netft":
        # numbered frames: corrupt or cut frames show up as sequence gaps
        assert dev.counters.lost == kinds.count("bad_checksum") + kinds.count("truncate")


@pytest.mark.parametrize("protocol", ["bota", "optoforce-6", "ati-serial", "line"])
def test_byte_at_a_time(kit, protocol):
    faults = kit.PROTOCOLS[protocol][3]
    kinds = script_kinds(faults, n_good=25, n_each=1, seed=2)
    emu, dev, got, indices, want, counts, _ = run_script(kit, protocol, kinds, chunk=1,
                                                         pause=0.0002)
    assert counts == want
    assert [s.valid for s in got] == [k == "good" for _i, k in indices]


@pytest.mark.parametrize("protocol", ["bota", "robotiq-ft300", "optoforce-3", "ati-netft"])
def test_burst_of_10000_frames(kit, protocol):
    faults = kit.PROTOCOLS[protocol][3]
    kinds = script_kinds(faults, n_good=10_000, n_each=10, seed=9)
    emu, dev, got, indices, want, counts, _ = run_script(kit, protocol, kinds)
    assert counts == want
    assert len(got) == want["frames"] and dev.counters.dropped == 0
    assert sum(s.valid for s in got) == 10_000


def test_bota_nan_and_infinity_are_invalid(kit):
    from devices.emulators.bota import encode_frame

    make, query, _expect, _f = kit.PROTOCOLS["bota"]
    with make(auto_stream=False) as emu, devices.open(kit.url_for(emu, query)) as dev:
        values = [(1.0, 2.0, 3.0, 0.1, 0.2, 0.3), (float("nan"), 0, 0, 0, 0, 0),
                  (0, float("inf"), 0, 0, 0, 0), (0, 0, 0, 0, 0, -float("inf")),
                  (0, 0, 5000.0, 0, 0, 0), (4.0, 5.0, 6.0, 0, 0, 0)]
        emu.write_raw([encode_frame(v, timestamp=k) for k, v in enumerate(values)])
        got = kit.collect(dev, lambda s: len(s) >= 6)
    assert [s.valid for s in got] == [True, False, False, False, False, True]
    assert [s.extras.get("invalid") for s in got[1:5]] == ["not finite"] * 3 + [
        "beyond sensor range"]
    assert all(np.all(np.isfinite(s.force)) and np.all(s.force == 0) for s in got[1:5])
    assert got[0].t_device == 0.0 and got[5].t_device == pytest.approx(5e-6)
    assert dev.counters.invalid == 4


def test_status_bits_are_reported(kit):
    from devices.emulators.bota import encode_frame

    with kit.PROTOCOLS["bota"][0](auto_stream=False) as emu:
        with devices.open(kit.url_for(emu)) as dev:
            emu.write_raw([encode_frame((1,) * 6), encode_frame((1,) * 6, status=0b0010)])
            got = kit.collect(dev, lambda s: len(s) >= 2)
    assert got[1].extras["invalid"] == "status 0x0002 (over-range)"
    assert got[1].extras["status"] == 2 and got[0].valid


def test_handshake_is_the_real_one(kit):
    make, query, _e, _f = kit.PROTOCOLS["bota"]
    with make(auto_stream=False) as emu, devices.open(kit.url_for(emu, query)) as dev:
        assert emu.config == {"temp_comp": 0, "calibrated": 1, "csv": 0, "baud": 4,
                              "sinc": 26}
        assert dev.info.rate_hz == pytest.approx(1 / (26 * 1.953125e-5))
    from devices.emulators.ati_serial import ATISerialEmulator

    with ATISerialEmulator(auto_stream=False) as emu:
        with devices.open(kit.url_for(emu, "bias=1")):
            assert kit.wait_for(lambda: emu.commands[-1:] == ["QS"], timeout=2)
            assert emu.commands[-4:] == ["CD A", "CD R", "SB", "QS"]
    from devices.emulators.robotiq import RobotiqEmulator

    with RobotiqEmulator(serial_number=42424242, auto_stream=False) as emu:
        with devices.open(kit.url_for(emu)) as dev:
            assert dev.info.serial == "42424242" and emu.registers[410] == 0x0200


def test_bota_streaming_at_boot_is_stopped_by_config_mode(kit):
    from devices.emulators.bota import BotaEmulator

    with BotaEmulator(stream_at_boot=True, rate_hz=2000) as emu:
        with devices.open(kit.url_for(emu, "sinc=26")) as dev:
            got = kit.collect(dev, lambda s: len(s) >= 100)
    assert len(got) >= 100 and all(s.valid for s in got)


def test_optoforce_device_zero_and_rate(kit):
    from devices.emulators.optoforce import OptoForceEmulator

    with OptoForceEmulator(axes=3, auto_stream=False) as emu:
        with devices.open(kit.url_for(emu, "rate=333&zero=1")) as dev:
            assert emu.rate_hz == pytest.approx(1000 / 3) and any(emu.zero)
            emu.write_raw(emu.script(["good"] * 3))
            got = kit.collect(dev, lambda s: len(s) >= 3)
    assert dev.info.rate_hz == 333 and len(got) == 3


@pytest.mark.parametrize("fmt", ["hx711", "hapkit"])
def test_line_formats(kit, fmt):
    from devices.emulators.line import LineEmulator

    with LineEmulator(format=fmt, auto_stream=False) as emu:
        with devices.open(emu.driver_url()) as dev:
            emu.write_raw(emu.script(["good"] * 5))
            got = kit.collect(dev, lambda s: len(s) >= 5)
    assert len(got) == 5 and all(s.valid for s in got)
    if fmt == "hx711":  # counts * scale (1/counts_per_n) = N on the z axis
        v = emu.signal(2, emu.frame_time(2))
        assert got[2].force[2] == pytest.approx(round(v[2] * 1000) / 1000)
    else:
        assert set(got[0].extras) == {"pos", "vel", "acc", "btn"}
        assert got[1].extras["btn"] == 1.0


def test_handshake_without_answer_is_one_clear_error(kit):
    from devices.emulators.line import LineEmulator

    # a board that prints lines but is not a Bota sensor: no r,0,C,0 ever comes back
    with LineEmulator(rate_hz=200) as emu:
        with pytest.raises(devices.HandshakeError) as err:
            devices.open(f"bota://{emu.port}?timeout=0.2")
    msg = str(err.value)
    assert "\n" not in msg and "no answer 'r,0,C,0'" in msg and emu.port in msg
    with pytest.raises(devices.HandshakeError, match="no valid Modbus answer"):
        with LineEmulator(auto_stream=False) as emu:
            devices.open(f"robotiq-ft300://{emu.port}?timeout=0.2")


def test_port_absent_is_one_clear_error(tmp_path):
    missing = tmp_path / "ttyUSB9"
    with pytest.raises(devices.DeviceNotFound) as err:
        devices.open(f"bota://{missing}")
    assert str(err.value) == (f"bota://{missing}: port {missing} not found (unplugged? "
                              "`interact devices list` shows the ports)")


def test_netft_sequence_stepping_back_is_a_resync_not_four_billion_lost(kit):
    """Issue 12: an RDT sequence that went back (the sensor restarted its counter, or the
    network repeated a datagram) counted ``lost=107374181125``."""
    make, query, _expect, _faults = kit.PROTOCOLS["ati-netft"]
    with make(auto_stream=False) as emu:
        with devices.open(kit.url_for(emu, query), spec=kit.SPEC, queue=10_000) as dev:
            kit.collect(dev, lambda s: False, timeout=0.05)  # the handshake's record
            base = dict(dev.counters.as_dict())
            kit.send(emu, emu.script(["good"] * 5))
            emu.rdt_sequence = 0  # restarted: 1, 2, 3 again
            kit.send(emu, emu.script(["good"] * 3))
            emu.rdt_sequence -= 1  # the last record once more
            kit.send(emu, emu.script(["good"] * 2))
            got = kit.collect(dev, lambda s: len(s) >= 10)
            counts = {k: dev.counters.as_dict()[k] - base[k] for k in ("lost", "resyncs")}
    assert len(got) == 10 and all(s.valid for s in got)
    assert counts == {"lost": 0, "resyncs": 2}
