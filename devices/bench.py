"""``interact bench devices``: frames decoded per second, per protocol.

For each protocol, a stream of clean frames made by its emulator's encoder is fed in 4 KiB
reads (as a serial port delivers them) through the real driver's decoding path, twice:
``decode_frames_per_s`` (binary protocols) stops at decoded arrays (framing, checks,
parsing), ``frames_per_s``
goes all the way to calibrated, validity-checked sample objects in the queue format the loop
reads. A 1 kHz sensor costs ``1000 / frames_per_s`` of a core.
"""

from __future__ import annotations

import argparse
import time
from typing import Any


def _streams(n: int) -> list[tuple[str, str, Any, bytes]]:
    """(protocol, url, emulator, stream bytes) for every byte-stream protocol."""
    from devices.emulators.ati_serial import ATISerialEmulator
    from devices.emulators.bota import BotaEmulator
    from devices.emulators.line import LineEmulator
    from devices.emulators.optoforce import OptoForceEmulator
    from devices.emulators.robotiq import RobotiqEmulator

    out = []
    emus = [("bota", BotaEmulator(link="/nonexistent")),
            ("robotiq-ft300", RobotiqEmulator(link="/nonexistent")),
            ("optoforce", OptoForceEmulator(link="/nonexistent", axes=6)),
            ("ati-serial", ATISerialEmulator(link="/nonexistent")),
            ("line", LineEmulator(link="/nonexistent", format="csv"))]
    for name, emu in emus:
        data = b"".join(emu.encode(i, i * 1e-3) for i in range(n))
        q = emu.driver_query()
        url = f"{name}:///bench" + (f"?{q}" if q else "")
        out.append((name if name != "optoforce" else "optoforce-6axis", url, emu, data))
    return out


def _time_feed(fn, data: bytes, chunk: int) -> tuple[int, float]:
    n = 0
    t = time.perf_counter()
    for k in range(0, len(data), chunk):
        n += fn(data[k:k + chunk])
    return n, time.perf_counter() - t


def run(args: argparse.Namespace) -> dict:
    import numpy as np

    import devices

    n_frames = getattr(args, "frames", 50_000)
    chunk = getattr(args, "chunk", 4096)
    results = []
    for protocol, url, _emu, data in _streams(n_frames):
        dev = devices.create(url)
        # decoding only (binary protocols): framing + check + parse to arrays; for text
        # protocols splitting and parsing are the same step as making samples
        n1 = t1 = None
        if hasattr(dev._new_decoder(), "length"):
            dev.decoder = dev._new_decoder()
            n1, t1 = _time_feed(lambda b, f=dev.decoder.feed: int(f(b).shape[0]), data, chunk)
        dev2 = devices.create(url)
        dev2.decoder = dev2._new_decoder()
        n2, t2 = _time_feed(lambda b, d=dev2: len(d._decode(b, 0)), data, chunk)
        results.append({"protocol": protocol, "frames": n2,
                        "frames_per_s": round(n2 / t2),
                        "decode_frames_per_s": round(n1 / t1) if n1 else None,
                        "core_share_at_1kHz": round(1000 / (n2 / t2), 5),
                        "bytes_per_frame": len(data) / n_frames})
    # Net F/T: datagrams of one record each, through the real _decode
    from devices.emulators.ati_netft import NetFTEmulator

    emu = NetFTEmulator()
    grams = [emu.encode(i, i * 1e-3) for i in range(n_frames)]
    dev = devices.create("ati-netft://127.0.0.1:1")
    t = time.perf_counter()
    n = sum(len(dev._decode(grams[k:k + 100], 0)) for k in range(0, len(grams), 100))
    dt = time.perf_counter() - t
    results.append({"protocol": "ati-netft", "frames": n, "frames_per_s": round(n / dt),
                    "decode_frames_per_s": None, "core_share_at_1kHz": round(1000 / (n / dt), 5),
                    "bytes_per_frame": 36.0})
    # mocks on a simulated clock: samples generated per second of CPU
    clk = devices.SimClock()
    with devices.open("mock://random-impacts?seed=1&interval=0.5&start=0", clock=clk) as m:
        t = time.perf_counter()
        count = 0
        for _ in range(50):
            clk.advance(1.0)
            count += len(m.poll())
        dt = time.perf_counter() - t
    results.append({"protocol": "mock-random-impacts", "frames": count,
                    "frames_per_s": round(count / dt), "decode_frames_per_s": None,
                    "core_share_at_1kHz": round(1000 / (count / dt), 5),
                    "bytes_per_frame": None})
    return {"frames_per_protocol": n_frames, "chunk_bytes": chunk,
            "numpy": np.__version__, "results": results}


def format_table(result: dict) -> str:
    lines = [f"{'protocol':22s} {'frames/s (samples)':>19s} {'frames/s (decode)':>18s} "
             f"{'core @1kHz':>11s}"]
    for r in result["results"]:
        dec = f"{r['decode_frames_per_s']:,}" if r["decode_frames_per_s"] else "-"
        lines.append(f"{r['protocol']:22s} {r['frames_per_s']:>19,} {dec:>18s} "
                     f"{100 * r['core_share_at_1kHz']:>10.2f}%")
    lines.append(f"({result['frames_per_protocol']} frames each, {result['chunk_bytes']}-byte "
                 "reads; samples = calibrated, validity-checked sample objects)")
    return "\n".join(lines)
