"""An emulated Novint Falcon below pyusb: a ``usb.backend.IBackend`` (the way pyftdi's
virtual backend works) that answers as the Falcon's FTDI chip and its firmware do.

The FTDI part: vendor control requests (0 reset/purge, 1 modem control DTR/RTS, 2 flow
control, 3 baud divisor, 4 line properties, 9 latency timer), bulk OUT 0x02, bulk IN 0x81
where every IN packet starts with two modem-status bytes and arrives at the latest after
the latency timer, even when empty. ``preloaded`` starts it with a firmware already
running, as after an earlier session (``falcon://?emulate=1`` without ``firmware=``).

The firmware part, as ../shared/PROTOCOLS.md describes the loader: at 9600 baud (divisor
0x4138) after DTR low -> high, ``0A 43 0D`` is answered ``0A 44 2C 0D``; then at divisor
0x15, ``41`` is echoed and every byte of the firmware after it is echoed back; switching to
divisor 0x0002 starts the uploaded firmware, which is accepted when it has ``firmware_size``
bytes (any size when None). A running firmware answers each 16-byte host frame with one
16-byte frame: encoder counts of a simulated end effector, buttons, homed flags.

The end effector is a mass held by a simulated hand (a spring to ``hand`` plus damping) and
pushed by the motors: the commanded torques tau = -command / 10000 become the Cartesian
force F = J^-T tau, so a test sees the force it sent come back as motion. Before homing the
encoders read ``unhomed_offset`` counts off; in homing mode the emulated user homes the
grip after ``home_frames`` frames.

Faults: ``loader_retries`` (the loader ignores that many ``0A 43 0D``), ``bad_echo_chunk``
(the echo of that 62-byte chunk has one byte wrong), ``frozen`` (the firmware takes
frames but stops answering; the FTDI still sends status packets), :meth:`unplug` /
:meth:`plug` (a power cycle: the firmware must be uploaded again), ``locked`` (opening
fails: access denied).
"""

from __future__ import annotations

import array
import errno
import threading
import time
from types import SimpleNamespace

import numpy as np
import usb.backend
import usb.core

from devices.drivers import falcon_kinematics as kin
from devices.drivers.falcon import PID, VID, decode_frame, encode_frame

STATUS = b"\x31\x60"  # FTDI modem status + line status bytes
CHUNK = 62
BAUD_LOADER, BAUD_UPLOAD, BAUD_RUN = 0x4138, 0x15, 0x0002


class EmulatedFalcon:
    """The FTDI chip and the firmware of one Falcon."""

    def __init__(self, *, preloaded: bool = False, serial: str = "FALCONEMU",
                 firmware_size: int | None = None,
                 hand: tuple[float, float, float] = (0.0, 0.0, 0.11), mass: float = 0.15,
                 hand_stiffness: float = 300.0, damping: float = 4.0,
                 home_frames: int = 30, unhomed_offset: int = 150, bus: int = 1,
                 address: int = 7) -> None:
        self.serial = serial
        self.firmware_size = firmware_size
        self.hand = np.asarray(hand, float)
        self.mass, self.hand_stiffness, self.damping = mass, hand_stiffness, damping
        self.home_frames = home_frames
        self.unhomed_offset = unhomed_offset
        self.bus, self.address = bus, address
        self.buttons = 0
        self.loader_retries = 0
        self.bad_echo_chunk: int | None = None
        self.frozen = False
        self.locked = False
        self.plugged = True
        self.is_open = False
        self.control_log: list[tuple[int, int, int]] = []  # (bRequest, wValue, wIndex)
        self.commands: list[tuple[int, tuple[int, ...], int]] = []  # (t ns, motor cmds, byte13)
        self.received_firmware = bytearray()
        self._lock = threading.Lock()
        self._power_on()
        if preloaded:  # a firmware uploaded earlier, still running since power-up
            self.mode = "running"
            self.baud, self.latency_ms = BAUD_RUN, 1

    # --- power and FTDI state ----------------------------------------------------------
    def _power_on(self) -> None:
        self.baud = 0x4138
        self.latency_ms = 16
        self.dtr = self.rts = False
        self._dtr_was_low = self._dtr_pulsed = False
        self.mode = "boot"  # boot -> loader -> upload -> running | dead
        self._loader_tries = 0
        self._in = bytearray()
        self._ready_at = 0.0
        self.received_firmware = bytearray()
        self.p = self.hand.copy()
        self.v = np.zeros(3)
        self.homed = 0
        self._homing_frames = 0
        self.leds = 0
        self._t_last: float | None = None
        self._pending_echo_chunk = 0

    def unplug(self) -> None:
        self.plugged = False

    def plug(self) -> None:
        with self._lock:
            self._power_on()
        self.plugged = True

    def _require(self) -> None:
        if not self.plugged:
            raise usb.core.USBError("No such device (it may have been disconnected)",
                                    errno=errno.ENODEV)

    def control(self, request_type: int, request: int, value: int, index: int) -> None:
        self._require()
        if request_type != 0x40:
            return
        with self._lock:
            self.control_log.append((request, value, index))
            if request == 0 and value in (1, 2):  # purge RX / TX
                if value == 1:
                    self._in.clear()
            elif request == 1:  # modem control: high byte = mask, low byte = level
                if value & 0x0100:
                    self.dtr = bool(value & 0x01)
                    if not self.dtr:
                        self._dtr_was_low = True
                    elif self._dtr_was_low:
                        self._dtr_pulsed = True  # low -> high: the loader resets
                if value & 0x0200:
                    self.rts = bool(value & 0x02)
            elif request == 3:
                self.baud = value
                if value == BAUD_RUN and self.mode == "upload":
                    ok = self.received_firmware and (
                        self.firmware_size is None
                        or len(self.received_firmware) == self.firmware_size)
                    self.mode = "running" if ok else "dead"
            elif request == 9:
                self.latency_ms = value

    # --- bulk transfers ----------------------------------------------------------------
    def write(self, data: bytes) -> int:
        self._require()
        with self._lock:
            if self.mode in ("boot", "loader") and self.baud == BAUD_LOADER:
                if data == b"\x0a\x43\x0d" and self._dtr_pulsed:
                    self._loader_tries += 1
                    if self._loader_tries > self.loader_retries:
                        self.mode = "loader"
                        self._queue(b"\x0a\x44\x2c\x0d")
            elif self.mode == "loader" and self.baud == BAUD_UPLOAD and data == b"\x41":
                self.mode = "upload"
                self._queue(b"\x41")
            elif self.mode == "upload":
                self.received_firmware += data
                echo = bytearray(data)
                if self._pending_echo_chunk == self.bad_echo_chunk and echo:
                    echo[len(echo) // 2] ^= 0x01
                self._pending_echo_chunk += 1
                self._queue(bytes(echo))
            elif self.mode == "running":
                self._firmware_io(data)
        return len(data)

    def _queue(self, data: bytes, delay: float = 0.0002) -> None:
        self._in += data
        self._ready_at = time.monotonic() + delay

    def read(self, size: int, timeout_ms: int) -> bytes:
        """Up to ``size`` bytes: 2 status bytes, then data once it is there, or status only
        when the latency timer runs out first."""
        self._require()
        latency = max(self.latency_ms, 1) / 1000.0
        deadline = time.monotonic() + min(latency, timeout_ms / 1000.0 if timeout_ms else latency)
        while True:
            with self._lock:
                if self._in and time.monotonic() >= self._ready_at:
                    n = max(size - 2, 0)
                    out = bytes(self._in[:n])
                    del self._in[:n]
                    return STATUS + out
            now = time.monotonic()
            if now >= deadline:
                return STATUS
            time.sleep(min(deadline - now, 0.0002))
            self._require()

    # --- the firmware ------------------------------------------------------------------
    def _firmware_io(self, data: bytes) -> None:
        """Take the host frame (motor commands, LEDs, homing) and, unless frozen, answer
        with the encoders about one USB frame (~1 ms) later."""
        for k in range(0, len(data) - 15):
            decoded = decode_frame(data[k:k + 16])
            if decoded is None:
                continue
            cmds, byte13 = decoded
            self.commands.append((time.perf_counter_ns(), tuple(int(c) for c in cmds), byte13))
            self.leds = byte13 & 0x0E
            if byte13 & 0x01 and self.homed != 7:
                self._homing_frames += 1
                if self._homing_frames >= self.home_frames:
                    self.homed = 7
            self._simulate(cmds)
            if self.frozen:
                return
            enc = self.encoders()
            if self.homed != 7:
                enc = enc - self.unhomed_offset
            enc = np.clip(enc, -32768, 32767)
            self._queue(encode_frame(enc, self.homed << 4 | self.buttons & 0xF), delay=0.0008)
            return

    def _simulate(self, cmds: np.ndarray) -> None:
        now = time.monotonic()
        dt = 0.001 if self._t_last is None else min(max(now - self._t_last, 1e-5), 0.01)
        self._t_last = now
        tau = np.asarray(cmds, float) / kin.TORQUE_TO_COMMAND
        jac = kin.angle_jacobian(self.p)  # dtheta/dp; F = J^-T tau with J = dp/dtheta
        force = jac.T @ tau
        f = force + self.hand_stiffness * (self.hand - self.p) - self.damping * self.v
        self.v = self.v + dt * f / self.mass
        self.p = self.p + dt * self.v
        _, ok = kin.inverse(self.p)
        if not ok:  # the arm's mechanical end stop
            self.p = self.p - dt * self.v
            self.v[:] = 0.0

    def encoders(self) -> np.ndarray:
        theta, _ = kin.inverse(self.p)
        return np.round(kin.angle_to_encoder(theta)).astype(np.int64)

    # --- descriptors -------------------------------------------------------------------
    def device_descriptor(self) -> SimpleNamespace:
        return SimpleNamespace(
            bLength=18, bDescriptorType=1, bcdUSB=0x0200, bDeviceClass=0, bDeviceSubClass=0,
            bDeviceProtocol=0, bMaxPacketSize0=8, idVendor=VID, idProduct=PID, bcdDevice=0x0600,
            iManufacturer=1, iProduct=2, iSerialNumber=3, bNumConfigurations=1,
            address=self.address, bus=self.bus, port_number=1, port_numbers=(1,), speed=2)

    def string(self, index: int) -> str:
        return {1: "Novint Technologies Inc.", 2: "FALCON HAPTIC", 3: self.serial}.get(index, "")


class FalconBackend(usb.backend.IBackend):
    """pyusb backend serving :class:`EmulatedFalcon` devices."""

    def __init__(self, falcons: list[EmulatedFalcon]) -> None:
        self.falcons = falcons

    def enumerate_devices(self):
        yield from (f for f in self.falcons if f.plugged)

    def get_device_descriptor(self, dev: EmulatedFalcon) -> SimpleNamespace:
        return dev.device_descriptor()

    def get_configuration_descriptor(self, dev: EmulatedFalcon, config: int) -> SimpleNamespace:
        return SimpleNamespace(bLength=9, bDescriptorType=2, wTotalLength=32, bNumInterfaces=1,
                               bConfigurationValue=1, iConfiguration=0, bmAttributes=0x80,
                               bMaxPower=45, extra_descriptors=[])

    def get_interface_descriptor(self, dev, intf, alt, config) -> SimpleNamespace:
        return SimpleNamespace(bLength=9, bDescriptorType=4, bInterfaceNumber=0,
                               bAlternateSetting=0, bNumEndpoints=2, bInterfaceClass=0xFF,
                               bInterfaceSubClass=0xFF, bInterfaceProtocol=0xFF, iInterface=2,
                               extra_descriptors=[])

    def get_endpoint_descriptor(self, dev, ep, intf, alt, config) -> SimpleNamespace:
        address = (0x81, 0x02)[ep]
        return SimpleNamespace(bLength=7, bDescriptorType=5, bEndpointAddress=address,
                               bmAttributes=0x02, wMaxPacketSize=64, bInterval=0, bRefresh=0,
                               bSynchAddress=0, extra_descriptors=[])

    def open_device(self, dev: EmulatedFalcon) -> EmulatedFalcon:
        dev._require()
        if dev.locked:
            raise usb.core.USBError("Access denied (insufficient permissions)",
                                    errno=errno.EACCES)
        dev.is_open = True
        return dev

    def close_device(self, handle: EmulatedFalcon) -> None:
        handle.is_open = False

    def set_configuration(self, handle: EmulatedFalcon, config_value: int) -> None:
        handle._require()

    def get_configuration(self, handle: EmulatedFalcon) -> int:
        handle._require()
        return 1

    def claim_interface(self, handle: EmulatedFalcon, intf: int) -> None:
        handle._require()

    def release_interface(self, handle: EmulatedFalcon, intf: int) -> None:
        pass

    def is_kernel_driver_active(self, handle: EmulatedFalcon, intf: int) -> bool:
        return False

    def detach_kernel_driver(self, handle: EmulatedFalcon, intf: int) -> None:
        pass

    def ctrl_transfer(self, handle: EmulatedFalcon, bmRequestType: int, bRequest: int,  # noqa: N803
                      wValue: int, wIndex: int, data: array.array, timeout: int) -> int:  # noqa: N803
        handle._require()
        if bmRequestType == 0x80 and bRequest == 6 and wValue >> 8 == 3:  # string descriptor
            index = wValue & 0xFF
            raw = (b"\x04\x03\x09\x04" if index == 0 else
                   bytes([2 + 2 * len(handle.string(index)), 3])
                   + handle.string(index).encode("utf-16-le"))
            n = min(len(raw), len(data))
            data[:n] = array.array("B", raw[:n])
            return n
        handle.control(bmRequestType, bRequest, wValue, wIndex)
        return len(data)

    def bulk_write(self, handle: EmulatedFalcon, ep: int, intf: int, data: array.array,
                   timeout: int) -> int:
        return handle.write(bytes(data))

    def bulk_read(self, handle: EmulatedFalcon, ep: int, intf: int, buff: array.array,
                  timeout: int) -> int:
        out = handle.read(len(buff), timeout)
        buff[:len(out)] = array.array("B", out)
        return len(out)
