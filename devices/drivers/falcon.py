"""Novint Falcon over pyusb: ``falcon://[INDEX]?firmware=PATH``, a 3-DoF haptic handle.

Facts from ../shared/PROTOCOLS.md (libnifalcon: FalconCommLibUSB, FalconFirmwareNovintSDK,
FalconFirmware, FalconKinematicStamper):

- USB 0403:cb48, an FTDI chip driven by vendor control requests (0 purge, 1 DTR/RTS, 3 baud
  divisor, 4 line, 2 flow, 9 latency) and bulk OUT 0x02 / IN 0x81; every IN packet starts
  with 2 FTDI status bytes.
- The firmware is lost at every power-up and is Novint's: it is never shipped; point
  ``firmware=`` at your own copy. On open the driver first checks whether a firmware
  already answers (then it does not upload, unless ``reload=1``). Upload: purge; latency
  16 ms; 9600 baud 8N1; RTS low, DTR low then high; ``0A 43 0D`` -> ``0A 44 2C 0D`` (retried);
  DTR low; divisor 0x15; ``41`` -> ``41``; the file in 62-byte chunks, each echoed back and
  compared; then latency 1 ms, divisor 0x0002, purge. A firmware that does not answer the
  I/O frames after that was rejected.
- I/O: the host runs the loop, one 16-byte frame out and one in (about 1 kHz at 1 ms
  latency). ``<``, 14 characters each 0x41 + a nibble, ``>``. Out: three int16 motor
  commands, 4 nibbles each, least significant first, then LEDs (green 0x2, blue 0x4, red
  0x8) | homing mode 0x1. In: three int16 encoder counts the same way, then a byte whose low
  nibble is the buttons and bits 4-6 the homed flags of the three encoders.
- Kinematics: :mod:`devices.drivers.falcon_kinematics`. Forces: tau = J^T F, scaled down
  together (direction kept) so that max |tau| <= ``max_torque`` and -10000 tau fits int16.

Homing: until all three encoders report homed (pull the grip all the way out and push it
in), positions are not trustworthy: samples are invalid (``"not homed"``), the homing bit is
sent (``home=1``), and with ``leds=auto`` the LED is red, green once homed.

Device frame of the samples: x to the user's right, y up, z toward the user (out of the
device), metres, origin at the workspace centre, 0.11 m out along libnifalcon's z axis;
the workspace is +-5 cm in x and y, +-4 cm in z. Velocity: finite differences, low-passed
at ``velocity_cutoff`` Hz. No frame for ``silence`` s, or a USB error saying the device is
gone, is a disconnect; the force output is zeroed first.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from common.paths import MiB, read_bounded
from devices import usbio
from devices.base import Device, DeviceSpec, Option, UsbId
from devices.drivers import falcon_kinematics as kin
from devices.errors import DeviceNotFound, DeviceOptionError, Disconnected, HandshakeError
from devices.samples import Sample

VID, PID = 0x0403, 0xCB48
EP_OUT, EP_IN = 0x02, 0x81
CENTER = np.array([0.0, 0.0, 0.11])
CHUNK = 62
MAX_FIRMWARE_BYTES = MiB  # Novint's firmware images are ~10 kB
LEDS = {"green": 0x2, "blue": 0x4, "red": 0x8}
HOMING_BIT = 0x1
ALL_HOMED = 0x7
SIO_RESET, SIO_MODEM, SIO_FLOW, SIO_BAUD, SIO_DATA, SIO_LATENCY = 0, 1, 2, 3, 4, 9
PURGE_RX, PURGE_TX = 1, 2
DTR_LOW, DTR_HIGH, RTS_LOW = 0x0100, 0x0101, 0x0200
BAUD_9600, BAUD_UPLOAD, BAUD_RUN = 0x4138, 0x15, 0x0002


class FirmwareError(HandshakeError):
    """The firmware is missing, could not be uploaded, or was rejected by the Falcon."""


def encode_frame(values: np.ndarray, byte13: int) -> bytes:
    """``<`` + three int16 as 4 nibbles each (least significant first) + byte 13 + byte 14 +
    ``>``, every middle byte offset by 0x41. Host frames carry motor commands and the
    LED/homing nibble, device frames encoder counts and buttons | homed << 4."""
    u = np.asarray(values, np.int64).astype(np.int16).view(np.uint16).astype(np.int64)
    nibbles = ((u[:, None] >> np.array([0, 4, 8, 12])) & 0xF).ravel()
    return b"<" + bytes((nibbles + 0x41).tolist()) + bytes([(0x41 + byte13) & 0xFF, 0x41]) + b">"


def decode_frame(frame: bytes) -> tuple[np.ndarray, int] | None:
    """(three int16, byte 13 less 0x41) of a 16-byte frame; None when malformed."""
    if len(frame) != 16 or frame[0] != 0x3C or frame[15] != 0x3E:
        return None
    nib = np.frombuffer(frame, np.uint8, 12, 1).astype(np.int64) - 0x41
    if (nib < 0).any() or (nib > 15).any():
        return None
    u = nib[0::4] | nib[1::4] << 4 | nib[2::4] << 8 | nib[3::4] << 12
    return u.astype(np.uint16).view(np.int16).astype(np.int64), (frame[13] - 0x41) & 0xFF


class FalconDevice(Device):
    scheme = "falcon"
    kind = "handle"
    description = "Novint Falcon (pyusb, FTDI), 3-DoF haptic handle"
    USB_IDS = (UsbId(VID, PID, "Novint Falcon"),)
    BUS = "usb"
    OPTIONS: ClassVar[tuple[Option, ...]] = (
        Option("firmware", str, "", "your copy of Novint's firmware file (not shipped)"),
        Option("emulate", bool, False, "an emulated Falcon behind a fake pyusb backend"),
        Option("reload", bool, False, "upload the firmware even if one already answers"),
        Option("home", bool, True, "request homing until all three encoders are homed"),
        Option("leds", str, "auto", "auto (red until homed, then green), none, or a list "
                                    "like red,blue"),
        Option("max_torque", float, 30.0, "joint torque limit before -10000 scaling", min=0.0),
        Option("silence", float, 0.25, "seconds without a frame = disconnected", min=0.01),
        Option("velocity_cutoff", float, 50.0, "low-pass of the velocity estimate (Hz)",
               min=0.1),
        Option("loader_retries", int, 20, "tries of the boot loader check 0A 43 0D", min=1),
    )
    SPEC = DeviceSpec(max_force=8.9, max_stiffness=1500.0, max_damping=10.0,
                      workspace_radius=0.05, workspace_min=(-0.05, -0.05, -0.04),
                      workspace_max=(0.05, 0.05, 0.04))

    def __init__(self, target: str = "", **kw: Any) -> None:
        super().__init__(target, **kw)
        self.index = self._device_index(target)
        o = self.options
        if o["leds"] not in ("auto", "none"):
            try:
                self._fixed_leds = sum(LEDS[x.strip()] for x in o["leds"].split(","))
            except KeyError:
                raise DeviceOptionError(f"{self.url}: option leds={o['leds']!r}: use auto, none "
                                        "or names from red, green, blue") from None
        self.emulator: Any = None
        self._fake: Any = None
        if o["emulate"]:
            from devices.emulators.falcon import EmulatedFalcon, FalconBackend

            self.emulator = EmulatedFalcon(preloaded=not o["firmware"])
            self._fake = FalconBackend([self.emulator])
        self._backend: Any = None
        self._dev: Any = None
        self._force = np.zeros(3)
        self._inbuf = bytearray()
        self._reset_motion()

    def _reset_motion(self) -> None:
        self._p = CENTER.copy()  # libnifalcon frame; also the next Newton guess
        self._v = np.zeros(3)
        self._t_prev: int | None = None
        self.homed = 0
        self.buttons = 0
        self.encoders = np.zeros(3, np.int64)
        self._last_frame = time.monotonic()

    # ------------------------------------------------------------------ USB plumbing
    def _ctrl(self, request: int, value: int) -> None:
        try:
            self._dev.ctrl_transfer(0x40, request, value, 0, None, 1000)
        except Exception as exc:  # noqa: BLE001 - pyusb raises USBError and friends
            raise self._usb_failure(exc) from None

    def _write(self, data: bytes) -> None:
        try:
            self._dev.write(EP_OUT, data, 1000)
        except Exception as exc:  # noqa: BLE001
            raise self._usb_failure(exc) from None

    def _read_some(self, timeout_ms: int) -> bytes:
        """One IN packet without its 2 status bytes (b'' when only status came)."""
        import usb.core

        try:
            data = bytes(self._dev.read(EP_IN, 64, timeout_ms))
        except usb.core.USBTimeoutError:
            return b""
        except Exception as exc:  # noqa: BLE001
            raise self._usb_failure(exc) from None
        return data[2:]

    def _read_exactly(self, n: int, timeout: float) -> bytes:
        out = bytearray()
        deadline = time.monotonic() + timeout
        while len(out) < n and time.monotonic() < deadline:
            out += self._read_some(max(1, int((deadline - time.monotonic()) * 1000)))
        return bytes(out)

    def _usb_failure(self, exc: Exception) -> Exception:
        if usbio.lost(exc):
            return usbio.as_disconnect(exc)
        return HandshakeError(f"{self.url}: USB transfer failed: {exc}")

    # ------------------------------------------------------------------ connection
    def _connect(self) -> None:
        import usb.core
        import usb.util

        if self._backend is None:
            self._backend = usbio.usb_backend(self._fake)
        found = list(usb.core.find(find_all=True, idVendor=VID, idProduct=PID,
                                   backend=self._backend))
        if self.index >= len(found):
            raise DeviceNotFound(f"{self.url}: no Novint Falcon #{self.index} (found "
                                 f"{len(found)}; plugged in and powered? `interact devices "
                                 "list` shows the USB devices)")
        dev = found[self.index]
        where = f"USB device {dev.bus}-{dev.address} (Falcon #{self.index})"
        try:
            if dev.is_kernel_driver_active(0):
                dev.detach_kernel_driver(0)
            dev.set_configuration()
            usb.util.claim_interface(dev, 0)
        except Exception as exc:  # noqa: BLE001 - pyusb errors become user errors
            raise usbio.open_error(exc, self.url, where) from None
        self._dev = dev
        self.info.port = where
        try:
            self.info.serial = usb.util.get_string(dev, dev.iSerialNumber) or None
        except Exception:  # noqa: BLE001 - a serial number is nice to have, not needed
            self.info.serial = None
        self.info.model = "Novint Falcon"
        self.info.rate_hz = 1000.0
        try:
            self._start()
        except BaseException:
            self._disconnect()
            raise

    def _start(self) -> None:
        self._reset_motion()
        self._ctrl(SIO_RESET, PURGE_RX)
        self._ctrl(SIO_RESET, PURGE_TX)
        if not self.options["reload"] and self._firmware_answers():
            self.info.firmware = "running (already loaded)"
            return
        path = self.options["firmware"]
        if not path:
            raise FirmwareError(f"{self.url}: the Falcon has no firmware loaded; give "
                                "?firmware=PATH (your copy of Novint's firmware file, e.g. "
                                "test_firmware.bin from the Novint SDK; interact does not ship it)")
        try:
            image = read_bounded(path, MAX_FIRMWARE_BYTES)
        except OSError as exc:
            raise FirmwareError(f"{self.url}: firmware file {path}: {exc.strerror}") from None
        if not image:
            raise FirmwareError(f"{self.url}: firmware file {path} is empty")
        self._upload(image, path)
        if not self._firmware_answers():
            raise FirmwareError(f"{self.url}: firmware {path} was uploaded but the Falcon does "
                                "not answer: the file is not a Falcon firmware (rejected)")
        self.info.firmware = f"uploaded {Path(path).name} ({len(image)} bytes)"

    def _normal_mode(self) -> None:
        self._ctrl(SIO_LATENCY, 1)
        self._ctrl(SIO_BAUD, BAUD_RUN)
        self._ctrl(SIO_RESET, PURGE_RX)
        self._ctrl(SIO_RESET, PURGE_TX)
        self._inbuf.clear()

    def _firmware_answers(self) -> bool:
        self._normal_mode()
        for _ in range(10):
            self._write(encode_frame(np.zeros(3), 0))
            if self._await_frame(0.01) is not None:
                return True
        return False

    def _upload(self, image: bytes, path: str) -> None:
        for request, value in ((SIO_RESET, PURGE_RX), (SIO_RESET, PURGE_TX), (SIO_LATENCY, 16),
                               (SIO_BAUD, BAUD_9600), (SIO_DATA, 8), (SIO_FLOW, 0),
                               (SIO_MODEM, RTS_LOW), (SIO_MODEM, DTR_LOW),
                               (SIO_MODEM, DTR_HIGH)):
            self._ctrl(request, value)
        for _ in range(self.options["loader_retries"]):
            self._write(b"\x0a\x43\x0d")
            if self._read_exactly(4, 0.05) == b"\x0a\x44\x2c\x0d":
                break
        else:
            raise FirmwareError(f"{self.url}: the Falcon's boot loader did not answer 0A 43 0D "
                                f"({self.options['loader_retries']} tries); power-cycle it and "
                                "try again")
        self._ctrl(SIO_MODEM, DTR_LOW)
        self._ctrl(SIO_BAUD, BAUD_UPLOAD)
        self._write(b"\x41")
        got = self._read_exactly(1, 0.5)
        if got != b"\x41":
            raise FirmwareError(f"{self.url}: the boot loader did not echo 41 before the upload "
                                f"(got {got.hex(' ') or 'nothing'})")
        for k in range(0, len(image), CHUNK):
            chunk = image[k:k + CHUNK]
            self._write(chunk)
            echo = self._read_exactly(len(chunk), 1.0)
            if echo != chunk:
                bad = next((i for i, (a, b) in enumerate(zip(chunk, echo, strict=False))
                            if a != b), len(echo))
                got = f"0x{echo[bad]:02X}" if bad < len(echo) else "nothing"
                raise FirmwareError(
                    f"{self.url}: firmware upload of {path}: chunk {k // CHUNK} (bytes "
                    f"{k}-{k + len(chunk) - 1}) came back wrong at byte {k + bad} (sent "
                    f"0x{chunk[bad]:02X}, got {got}); check the USB cable and retry")
        self._normal_mode()

    def _disconnect(self) -> None:
        import usb.util

        if self._dev is not None:
            try:
                usb.util.dispose_resources(self._dev)
            except Exception:  # noqa: BLE001 - the device may be gone already
                pass
        self._dev = None

    # ------------------------------------------------------------------ the I/O loop
    def _byte13(self) -> int:
        o = self.options
        homing = HOMING_BIT if o["home"] and self.homed != ALL_HOMED else 0
        if o["leds"] == "auto":
            leds = LEDS["green"] if self.homed == ALL_HOMED else LEDS["red"]
        elif o["leds"] == "none":
            leds = 0
        else:
            leds = self._fixed_leds
        return leds | homing

    def _commands(self, force: np.ndarray) -> np.ndarray:
        if not force.any():
            return np.zeros(3, np.int64)
        return kin.motor_commands(self._p, force, self.options["max_torque"]).astype(np.int64)

    def _await_frame(self, timeout: float) -> tuple[np.ndarray, int] | None:
        deadline = time.monotonic() + timeout
        while True:
            start = self._inbuf.find(b"<")
            if start < 0:
                self._inbuf.clear()
            else:
                del self._inbuf[:start]
                if len(self._inbuf) >= 16:
                    decoded = decode_frame(bytes(self._inbuf[:16]))
                    if decoded is None:
                        self.counters.resyncs += 1
                        del self._inbuf[:1]
                        continue
                    del self._inbuf[:16]
                    return decoded
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            data = self._read_some(max(1, int(left * 1000)))
            self.counters.bytes += len(data)
            self._inbuf += data

    def _read(self) -> list[Sample]:
        force = self._force
        self._write(encode_frame(self._commands(force), self._byte13()))
        decoded = self._await_frame(0.01)
        now = time.monotonic()
        if decoded is None:
            if now - self._last_frame > self.options["silence"]:
                raise Disconnected(f"no frame from the Falcon for {self.options['silence']:g} s")
            return []
        self._last_frame = now
        self.counters.frames += 1
        self.encoders, status = decoded
        homed = status >> 4 & ALL_HOMED
        if homed != self.homed:  # homing moves the encoder origin: restart the velocity
            self._t_prev = None
            self._v[:] = 0.0
        self.buttons, self.homed = status & 0xF, homed
        t_ns = self.clock.now_ns()
        p, ok = kin.forward(kin.encoder_to_angle(self.encoders), self._p, tol=1e-6)
        ok = bool(ok)
        if ok:
            if self._t_prev is not None:
                dt = max((t_ns - self._t_prev) * 1e-9, 1e-6)
                alpha = math.exp(-2 * math.pi * self.options["velocity_cutoff"] * dt)
                self._v = alpha * self._v + (1 - alpha) * (p - self._p) / dt
            self._p = p
            self._t_prev = t_ns
        is_homed = homed == ALL_HOMED
        reason = None if ok and is_homed else ("not homed" if ok else
                                               "kinematics did not converge")
        extras = {"encoders": self.encoders.tolist(), "homed": int(self.homed)}
        return list(self.handle_samples((self._p - CENTER)[None, :], t_ns,
                                        velocity=self._v[None, :], buttons=[self.buttons],
                                        force_command=force[None, :], valid=[ok and is_homed],
                                        reasons=[reason], extras=[extras]))

    def _send_force(self, force: np.ndarray) -> None:
        self._force = np.asarray(force, float).copy()
        if self._dev is not None and not self._force.any():
            try:
                self._write(encode_frame(np.zeros(3), self._byte13()))  # zero goes out now
            except Disconnected:
                pass  # the reader thread reports the loss
