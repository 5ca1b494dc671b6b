"""Haptic handles in the loop: device samples drive sim.coupling, its forces go back.

One :meth:`HapticLink.tick` per loop tick: for every handle (or pose input such as a
SpaceMouse) take the newest sample, hand its position and velocity to the coupling (an
invalid sample, a disconnect or a reader error releases that handle's proxy), step the
world once through the coupling, and send each connected handle its force command. A
device's disconnect is already made safe by the device layer (zero force first, then the
event); the link then stops commanding it until it reconnects.

The session (interact/session.py) polls and records every device itself, so it calls the
parts of a tick instead: :meth:`HapticLink.feed` with the samples and connection state it
consumed, :meth:`~HapticLink.apply` before its own world step, :meth:`~HapticLink.command`
after it.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from devices.base import Device
from devices.errors import DeviceError, Disconnected
from devices.samples import Sample
from sim.config import SimConfig
from sim.coupling import CouplingConfig, HandleLimits, VirtualCoupling, proxies
from sim.world import World


def handle_limits(dev: Device) -> HandleLimits:
    """The coupling limits of a device: its spec's max force, stiffness and damping."""
    s = dev.info.spec
    return HandleLimits(s.max_force, s.max_stiffness, s.max_damping)


class HapticLink:
    """Couples ``devices`` (opened, kinds "handle" or "pose") to proxies in ``world``."""

    def __init__(self, world: World, devices: Sequence[Device],
                 configs: Sequence[CouplingConfig]) -> None:
        for dev in devices:
            if dev.kind not in ("handle", "pose"):
                raise DeviceError(f"{dev.url}: a {dev.kind} device has no position to couple")
        self.world = world
        self.devices = list(devices)
        self.coupling = VirtualCoupling(world, configs, [handle_limits(d) for d in devices])
        self.released = np.zeros(len(self.devices), np.int64)  # ticks without a good sample
        self.events: list[tuple[int, str, str]] = []  # (device index, kind, message)

    @classmethod
    def build(cls, cfg: SimConfig, n_characters: int, devices: Sequence[Device],
              configs: Sequence[CouplingConfig]) -> HapticLink:
        """A world with one proxy per device, and the link."""
        return cls(World(cfg, n_characters, proxies=proxies(configs)), devices, configs)

    def feed(self, i: int, samples: Sequence[Sample], up: bool = True) -> None:
        """Handle i's newest sample drives its proxy (an invalid one releases it); ``up``
        False (disconnected, reader error) releases it whatever came."""
        c = self.coupling
        if not up:
            c.release(i)
            return
        if samples:
            s = samples[-1]
            vel = getattr(s, "velocity", None)
            if vel is None:
                vel = s.extras.get("velocity")
            c.set_handle(i, s.position, vel, s.valid)

    def _feed(self, i: int, dev: Device) -> None:
        try:
            samples = dev.poll()
        except DeviceError as exc:
            self.coupling.release(i)
            self.events.append((i, "error", str(exc)))
            return
        up = True
        for e in dev.poll_events():
            self.events.append((i, e.kind, e.message))
            if e.kind in ("disconnected", "error", "reconnected"):
                up = e.kind == "reconnected"
        self.feed(i, samples, up and dev.connected)

    def apply(self) -> np.ndarray:
        """The coupling forces onto the proxies, before the world steps; returns the
        handles' force commands (H, 3), zero for released handles."""
        self.released += ~self.coupling.active
        return self.coupling.apply()

    def command(self, forces: np.ndarray) -> None:
        """Send each connected handle its force (pose inputs take none)."""
        for i, dev in enumerate(self.devices):
            if dev.kind == "handle" and dev.connected:
                try:
                    dev.set_force(forces[i])  # zero while released
                except (DeviceError, Disconnected):
                    pass  # the port went away meanwhile: its reader reports the loss

    def tick(self) -> np.ndarray:
        """Feed the newest samples, step the world once, command the handles; returns the
        force commands (H, 3), zero for released handles."""
        for i, dev in enumerate(self.devices):
            self._feed(i, dev)
        forces = self.apply()
        self.world.step()
        self.command(forces)
        return forces
