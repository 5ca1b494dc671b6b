"""Checksums used by the protocols, each as a table-driven scalar function (emulators, tests)
and a vectorised form over an ``(N, k)`` uint8 array of frames (decoders)."""

from __future__ import annotations

import numpy as np


def _reflected_table(poly: int) -> np.ndarray:
    table = np.zeros(256, np.uint16)
    for i in range(256):
        c = i
        for _ in range(8):
            c = (c >> 1) ^ poly if c & 1 else c >> 1
        table[i] = c
    return table


# CRC-16/X-25: poly 0x1021 reflected (0x8408), init 0xFFFF, xorout 0xFFFF; check 0x906E
X25_TABLE = _reflected_table(0x8408)
# CRC-16/MODBUS: poly 0x8005 reflected (0xA001), init 0xFFFF, xorout 0; check 0x4B37
MODBUS_TABLE = _reflected_table(0xA001)
_X25_LIST = X25_TABLE.tolist()
_MODBUS_LIST = MODBUS_TABLE.tolist()


def _crc_scalar(data: bytes, table: list[int], init: int, xorout: int) -> int:
    crc = init
    for b in data:
        crc = (crc >> 8) ^ table[(crc ^ b) & 0xFF]
    return crc ^ xorout


def crc16_x25(data: bytes) -> int:
    return _crc_scalar(data, _X25_LIST, 0xFFFF, 0xFFFF)


def crc16_modbus(data: bytes) -> int:
    return _crc_scalar(data, _MODBUS_LIST, 0xFFFF, 0x0000)


# Up to this many frames per read, the scalar table loop beats k vector steps: a 1 kHz sensor
# delivers one or two frames per read, and their latency is what the loop feels.
_SCALAR_ROWS = 4


def _crc_rows(rows: np.ndarray, table: np.ndarray, init: int, xorout: int) -> np.ndarray:
    """CRC of every row of ``rows`` (N, k) uint8 at once: k vector steps instead of N*k."""
    if rows.shape[0] <= _SCALAR_ROWS:
        table_list = _X25_LIST if table is X25_TABLE else _MODBUS_LIST
        return np.array([_crc_scalar(r.tobytes(), table_list, init, xorout) for r in rows],
                        np.uint16)
    crc = np.full(rows.shape[0], init, np.uint16)
    cols = rows.astype(np.uint16)
    for j in range(rows.shape[1]):
        crc = (crc >> 8) ^ table[(crc ^ cols[:, j]) & 0xFF]
    return crc ^ np.uint16(xorout)


def crc16_x25_rows(rows: np.ndarray) -> np.ndarray:
    return _crc_rows(rows, X25_TABLE, 0xFFFF, 0xFFFF)


def crc16_modbus_rows(rows: np.ndarray) -> np.ndarray:
    return _crc_rows(rows, MODBUS_TABLE, 0xFFFF, 0x0000)


def le16(rows: np.ndarray) -> np.ndarray:
    """Little-endian u16 from two uint8 columns (N, 2)."""
    return rows[:, 0].astype(np.uint16) | (rows[:, 1].astype(np.uint16) << 8)


def be16(rows: np.ndarray) -> np.ndarray:
    """Big-endian u16 from two uint8 columns (N, 2)."""
    return (rows[:, 0].astype(np.uint16) << 8) | rows[:, 1].astype(np.uint16)


def sum16(data: bytes) -> int:
    """16-bit sum of bytes (OptoForce)."""
    return sum(data) & 0xFFFF


def sum16_rows(rows: np.ndarray) -> np.ndarray:
    return (rows.sum(axis=1, dtype=np.uint32) & 0xFFFF).astype(np.uint16)
