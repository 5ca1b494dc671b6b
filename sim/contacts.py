"""What a physics view shows of each character beside its pose: the contacts MuJoCo resolved
on its body, with their normal forces, and the centre of pressure of the floor's reaction
(what MuJoCo's own viewer draws, plus the controller's CoP and stance foot).

The centre of pressure is where the floor's reaction acts as a whole. While the controller
balances a character (upright, on the floor) that is β (sim/controller.py): MuJoCo's normal
force f_N acts at the contacts' α, and the controller's torque (β − α) × f_N moves it to β.
Otherwise (falling, lying, standing up, or no controller) nothing moves it: it is α, the
contacts' force-weighted mean. The stance foot is the centre of the CoP's region (the feet
ellipse) while balancing.

Read on demand (at a recording's state rate, a window's frame rate), never per tick: the
contacts are those of the last physics step.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from sim.state import UPRIGHT

if TYPE_CHECKING:  # viewers and the recording's channels import this: no MuJoCo for them
    import mujoco

    from sim.controller import Controller, Support
    from sim.model import ModelLayout

CONTACT_SLOTS = 4
"""Contacts kept per character, the strongest first (standing: the two ends of the feet
capsule; lying: the trunk, and the feet when they touch too)."""
FLAT_SIZE = 5 + 6 * CONTACT_SLOTS  # numbers per character in :meth:`Contacts.flat`


@dataclass
class Contacts:
    """Per character (world frame, SI): ``point`` (N, K, 3) its contacts, the strongest
    first, and ``force`` (N, K, 3) the normal force on the character at each (zero: no
    contact in that slot); ``cop`` (N, 2) the floor's centre of pressure (x, z; on the floor,
    y = 0) and ``normal`` (N,) the floor's normal force f_N (0 in the air: there is no CoP);
    ``foot`` (N, 2) the stance foot (x, z), the centre of the CoP's region while the
    controller balances it (meaningless otherwise)."""

    point: np.ndarray
    force: np.ndarray
    cop: np.ndarray
    normal: np.ndarray
    foot: np.ndarray

    @property
    def n(self) -> int:
        return len(self.cop)

    def take(self, rows: slice | np.ndarray | int) -> Contacts:
        """Those of some characters (or, stacked over time, of some samples)."""
        return Contacts(self.point[rows], self.force[rows], self.cop[rows],
                        self.normal[rows], self.foot[rows])

    def flat(self) -> np.ndarray:
        """(..., :data:`FLAT_SIZE`): cop (2), f_N, foot (2), then each slot's point and
        force (6): a trajectory CSV's columns, in order."""
        lead = self.cop.shape[:-1]
        slots = np.concatenate([self.point, self.force], axis=-1).reshape(*lead, -1)
        return np.concatenate([self.cop, self.normal[..., None], self.foot, slots], axis=-1)

    @classmethod
    def from_flat(cls, a: np.ndarray) -> Contacts:
        """The inverse of :meth:`flat`."""
        a = np.asarray(a, float)
        slots = a[..., 5:].reshape(*a.shape[:-1], CONTACT_SLOTS, 6)
        return cls(slots[..., :3], slots[..., 3:], a[..., 0:2], a[..., 2], a[..., 3:5])


def read_contacts(model: mujoco.MjModel, data: mujoco.MjData, layout: ModelLayout,
                  controller: Controller | None, support: Support, geom_owner: np.ndarray,
                  kin: np.ndarray | None = None) -> Contacts:
    """The characters' contacts after the last step (``geom_owner``: the character owning
    each geom, N for none) and their centres of pressure (``support``: the f_N and α the
    controller read). With ``kin``, the world's physics reading that ``support`` views
    (sim.kernels' layout), by the compiled :func:`sim.kernels.contacts` (a recording reads
    the contacts 100 times a second: ~25 µs of numpy each, 4 compiled); else by the numpy
    here, its reference (they agree to the bit)."""
    n = layout.n_characters
    point = np.zeros((n, CONTACT_SLOTS, 3))
    force = np.zeros((n, CONTACT_SLOTS, 3))
    if kin is not None:
        from sim import kernels

        cop, foot, normal = np.empty((n, 2)), np.empty((n, 2)), np.empty(n)
        con = data.contact
        ctrl = controller
        kernels.contacts(con.geom, con.pos, con.frame, con.efc_address, data.efc_force,
                         geom_owner, kin, _NO_STATE if ctrl is None else ctrl.state,
                         _NO_XZ if ctrl is None else ctrl.cop,
                         _NO_XZ if ctrl is None else ctrl.foot, point, force, cop, normal, foot)
        return Contacts(point, force, cop, normal, foot)
    if data.ncon:
        _contact_slots(data.contact, data.efc_force, geom_owner, point, force)
    cop = support.point[:, ::2].copy()
    foot = cop.copy()
    if controller is not None:
        balancing = (controller.state == UPRIGHT) & (support.normal > 0.0)
        cop[balancing] = controller.cop[balancing]
        foot = controller.foot.copy()
    return Contacts(point, force, cop, support.normal.copy(), foot)


_NO_STATE, _NO_XZ = np.zeros(0, np.int64), np.zeros((0, 2))  # no controller, for the kernel


def _contact_slots(con: mujoco._structs._MjContactList, efc_force: np.ndarray,
                   geom_owner: np.ndarray, point: np.ndarray, force: np.ndarray) -> None:
    """Per character its strongest contacts, into ``point`` and ``force`` (zeros)."""
    n, ncon = len(point), len(con.geom)
    adr = con.efc_address
    fn = efc_force[adr]  # address -1 (no constraint, no force) read the last: zeroed
    fn[adr < 0] = 0.0
    owner = geom_owner[con.geom]  # (C, 2)
    who, which, sign = owner[:, 1], np.arange(ncon), np.ones(ncon)
    if np.count_nonzero(owner[:, 0] < n):  # a character as geom 1 too (another's, an
        # object's partner): each contact once per character in it, reversed on geom 1
        who = np.concatenate([who, owner[:, 0]])
        which = np.concatenate([which, which])
        sign = np.concatenate([sign, -sign])
    f = fn[which]
    keep = np.flatnonzero((who < n) & (f > 0.0))
    order = keep[np.lexsort((-f[keep], who[keep]))]  # by character, the strongest first
    who, which = who[order], which[order]
    rank = np.arange(len(who)) - np.searchsorted(who, who)
    slot = rank < CONTACT_SLOTS
    who, which, rank = who[slot], which[slot], rank[slot]
    point[who, rank] = con.pos[which]
    # MuJoCo's normal points from geom 1 to geom 2: the force on geom 2's owner
    force[who, rank] = con.frame[which, :3] * (fn[which] * sign[order][slot])[:, None]
