"""Shared helpers for the device tests: the protocols with their emulators, and collectors."""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
import pytest

from devices.emulators.ati_netft import NetFTEmulator
from devices.emulators.ati_serial import ATISerialEmulator
from devices.emulators.base import UdpEmulator
from devices.emulators.bota import BotaEmulator
from devices.emulators.line import LineEmulator
from devices.emulators.optoforce import OptoForceEmulator
from devices.emulators.robotiq import RobotiqEmulator


def _bota(emu, i):  # float32-exact: what went on the wire
    return np.float32(emu.signal(i, emu.frame_time(i))).astype(np.float64)


def _robotiq(emu, i):  # raw/100 N and raw/1000 N·m
    v = np.array(emu.signal(i, emu.frame_time(i)))
    raw = np.round(v * [100, 100, 100, 1000, 1000, 1000])
    return raw * [0.01, 0.01, 0.01, 0.001, 0.001, 0.001]


def _opto(emu, i):  # counts / counts per unit
    c = np.array(emu.counts_at(i, emu.frame_time(i)), float)
    c[emu.axes:] = 0.0
    return np.concatenate([c[:3] / emu.counts_per_n, c[3:] / emu.counts_per_nm])


def _ati(emu, i):
    c = np.array(emu.counts_at(i, emu.frame_time(i)), float)
    return np.concatenate([c[:3] / emu.cpf, c[3:] / emu.cpt])


def _netft(emu, i):
    v = emu.signal(i, emu.frame_time(i))
    c = np.array([round(x * emu.cpf) for x in v[:3]] + [round(x * emu.cpt) for x in v[3:]],
                 float) - emu.bias
    return np.concatenate([c[:3] / emu.cpf, c[3:] / emu.cpt])


def _line(emu, i):
    v = emu.signal(i, emu.frame_time(i))
    return np.array([float(f"{x:.4f}") for x in v[:3]] + [0.0] * 3)


# name -> (emulator factory, extra query, expected wrench of frame i, faults it supports)
PROTOCOLS: dict[str, tuple[Callable, str, Callable, tuple[str, ...]]] = {
    "bota": (lambda **kw: BotaEmulator(**kw), "sinc=26", _bota,
             ("garbage", "bad_checksum", "truncate", "status", "nan", "range")),
    "robotiq-ft300": (lambda **kw: RobotiqEmulator(**kw), "", _robotiq,
                      ("garbage", "bad_checksum", "truncate", "range")),
    "optoforce-3": (lambda **kw: OptoForceEmulator(axes=3, **kw), "", _opto,
                    ("garbage", "bad_checksum", "truncate", "status", "range")),
    "optoforce-6": (lambda **kw: OptoForceEmulator(axes=6, counts_per_n=50,
                                                   counts_per_nm=2000, **kw), "", _opto,
                    ("garbage", "bad_checksum", "truncate", "status", "range")),
    "ati-serial": (lambda **kw: ATISerialEmulator(**kw), "", _ati,
                   ("garbage", "truncate", "status", "range")),
    "ati-netft": (lambda **kw: NetFTEmulator(**kw), "", _netft,
                  ("garbage", "truncate", "status", "range")),
    "line": (lambda **kw: LineEmulator(format="csv", **kw), "", _line,
             ("garbage", "truncate", "range")),
}
# a range that every emulator's "range" fault exceeds and no clean frame does
SPEC = {"force_range": (250.0, 250.0, 250.0), "torque_range": (20.0, 20.0, 20.0)}


def url_for(emu, extra: str = "") -> str:
    url = emu.driver_url()
    if extra:
        url += ("&" if "?" in url else "?") + extra
    return url


def send(emu, pieces: list[bytes], chunk: int | None = None, pause: float = 0.0) -> None:
    if isinstance(emu, UdpEmulator):
        # datagrams, paced as a device would (a burst beyond the socket buffer is lost)
        for k, p in enumerate(pieces):
            emu.send_chunk(p)
            if pause or k % 10 == 9:
                time.sleep(pause or 0.0005)
    else:
        emu.write_raw(pieces, chunk=chunk, pause=pause)


def collect(dev, until: Callable[[list], bool], timeout: float = 10.0,
            settle: float = 0.05) -> list:
    """Poll until ``until(samples)`` holds (or timeout), then a little longer for extras."""
    out: list = []
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and not until(out):
        out += dev.poll()
        time.sleep(0.005)
    time.sleep(settle)
    out += dev.poll()
    return out


def poll_n(dev, n: int, timeout: float = 3.0) -> list:
    """Poll until ``n`` samples came (or timeout); returns what came, maybe fewer or more."""
    out: list = []
    deadline = time.monotonic() + timeout
    while len(out) < n and time.monotonic() < deadline:
        out += dev.poll()
        time.sleep(0.005)
    return out


def wait_for(pred: Callable[[], bool], timeout: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(0.01)
    return pred()


@pytest.fixture(params=sorted(PROTOCOLS))
def protocol(request):
    return request.param


@pytest.fixture
def kit():
    """The helpers above, for test modules (conftest is not importable under importlib)."""
    import types

    return types.SimpleNamespace(PROTOCOLS=PROTOCOLS, SPEC=SPEC, url_for=url_for, send=send,
                                 collect=collect, poll_n=poll_n, wait_for=wait_for)
