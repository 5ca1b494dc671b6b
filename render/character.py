"""The character adapter: skeleton joint transforms in S_r -> body-part instances in the world.

Every body part is rigid in the frame of one joint: the bone from joint p to its child c turns
with p, so a capsule between them is a fixed shape in p's frame. The part table is computed
once from the skeleton's rest pose; a frame is then two batched matrix products over
(characters x parts), whatever the number of characters.

The look (proportions and colours) is a table keyed by the joint at which a part ENDS (the
skeleton's convention for ``radius``); bones it does not name are drawn as plain capsules,
so any skeleton renders.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from common import rotations as rot
from render import scene as S
from sim.skeleton import Skeleton, forward_kinematics

COLORS = {
    "skin": (0.93, 0.75, 0.62),
    "hair": (0.23, 0.16, 0.11),
    "trousers": (0.20, 0.23, 0.33),
    "shoes": (0.13, 0.12, 0.12),
    "eyes": (0.08, 0.08, 0.10),
}
# Shirt colours, one per character in turn, so members of a crowd can be told apart.
SHIRTS = np.array([
    (0.85, 0.33, 0.22), (0.22, 0.50, 0.80), (0.25, 0.62, 0.38), (0.86, 0.66, 0.20),
    (0.55, 0.35, 0.70), (0.20, 0.62, 0.66), (0.80, 0.42, 0.60), (0.60, 0.60, 0.62),
])


@dataclass(frozen=True)
class Look:
    """How the part ending at a joint is drawn: colour group, cross-section scale (x, z of the
    part's frame, relative to the skeleton radius), radius factor, how far the part reaches
    beyond its start joint (back) and end joint (forward), in metres, and whether it casts a
    shadow (parts inside others' shadows need not: each caster costs a floor quad)."""

    color: str
    sx: float = 1.0
    sz: float = 1.0
    radius: float = 1.0
    back: float = 0.0
    forward: float = 0.0
    shadow: bool = True


LOOKS: dict[str, Look] = {
    "pelvis": Look("trousers", 1.32, 0.95, 1.0),
    "spine": Look("shirt", 1.30, 0.88, shadow=False),
    "chest": Look("shirt", 1.36, 0.84),
    "neck": Look("shirt", 1.30, 0.84, 0.95, forward=-0.09, shadow=False),
    "head": Look("skin", shadow=False),
    "head_end": Look("skin", 0.88, 1.0, 0.92, back=-0.04),
    "shoulder_l": Look("shirt", radius=0.95, shadow=False),
    "shoulder_r": Look("shirt", radius=0.95, shadow=False),
    "elbow_l": Look("shirt", radius=1.05), "elbow_r": Look("shirt", radius=1.05),
    "wrist_l": Look("skin"), "wrist_r": Look("skin"),
    "hand_l": Look("skin", 0.75, 1.0, 1.0, forward=0.02, shadow=False),
    "hand_r": Look("skin", 0.75, 1.0, 1.0, forward=0.02, shadow=False),
    "hip_l": Look("trousers", shadow=False), "hip_r": Look("trousers", shadow=False),
    "knee_l": Look("trousers"), "knee_r": Look("trousers"),
    "ankle_l": Look("trousers", radius=1.05), "ankle_r": Look("trousers", radius=1.05),
    "toe_l": Look("shoes", 1.25, 0.80, 1.15, back=0.055), "toe_r": Look("shoes", 1.25, 0.80,
                                                                        1.15, back=0.055),
}
DEFAULT_LOOK = Look("shirt")


def _align_y(d: np.ndarray) -> np.ndarray:
    """The smallest rotation taking +y to the unit vector d (3x3)."""
    y = np.array([0.0, 1.0, 0.0])
    v = np.cross(y, d)
    c = float(np.dot(y, d))
    if c < -0.999999:
        return np.diag([1.0, -1.0, -1.0])
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx / (1 + c)


@dataclass
class PartTable:
    """Body parts, each fixed in the frame of joint ``joint[k]``: centre, rotation, capsule
    params (radius, half-length), per-axis scale and colour group."""

    names: list[str]
    joint: np.ndarray  # (P,) int
    center: np.ndarray  # (P, 3) in the joint's frame
    rot: np.ndarray  # (P, 3, 3) part frame in the joint's frame
    params: np.ndarray  # (P, 2)
    scale: np.ndarray  # (P, 3)
    color: list[str]
    shadow: np.ndarray  # (P,) bool


def build_parts(skel: Skeleton, looks: dict[str, Look] | None = None) -> PartTable:
    """One part per bone (parent -> child) plus the root; plus hair and eyes on a joint named
    ``head`` whose child ends the head, so the face shows which way the character looks."""
    looks = LOOKS if looks is None else looks
    names, joint, center, rots, params, scale, color, shadow = [], [], [], [], [], [], [], []

    def add(name, j, c, r3, prm, sc, col, casts=False):
        shadow.append(casts)
        names.append(name)
        joint.append(j)
        center.append(np.asarray(c, float))
        rots.append(r3)
        params.append(prm)
        scale.append(sc)
        color.append(col)

    root = int(np.flatnonzero(skel.parents < 0)[0])
    lk = looks.get(skel.names[root], DEFAULT_LOOK)
    r = skel.radius[root] * lk.radius
    add(skel.names[root], root, [0, 0, 0], np.eye(3), (r, 0.0), (lk.sx, 1.0, lk.sz), lk.color,
        lk.shadow)
    for p, c in skel.bones():
        lk = looks.get(skel.names[c], DEFAULT_LOOK)
        off = skel.offsets[c]
        length = float(np.linalg.norm(off))
        d = off / length if length > 1e-9 else np.array([0.0, 1.0, 0.0])
        r = skel.radius[c] * lk.radius
        half = (length + lk.back + lk.forward) / 2
        mid = d * ((length + lk.forward - lk.back) / 2)
        add(skel.names[c], p, mid, _align_y(d), (r, half), (lk.sx, 1.0, lk.sz), lk.color,
            lk.shadow)
    # face details on the head part: hair cap behind and above, two eyes in front
    if "head" in skel.names:
        h = skel.index("head")
        kids = np.flatnonzero(skel.parents == h)
        if kids.size:
            k = names.index(skel.names[kids[0]])  # the head part added above
            mid, rh = center[k], params[k][0]
            add("hair", h, mid + [0.0, 0.014, -0.02], rots[k], (rh * 1.05, params[k][1]),
                scale[k], "hair")
            for side in (1.0, -1.0):
                add("eye", h, mid + [side * 0.03, 0.01, rh * 0.9], np.eye(3), (0.011, 0.0),
                    (1.0, 1.25, 0.6), "eyes")
            add("nose", h, mid + [0.0, -0.012, rh * 0.95], np.eye(3), (0.016, 0.0),
                (0.8, 1.1, 1.0), "skin")
    return PartTable(names, np.array(joint), np.array(center), np.array(rots),
                     np.array(params, float), np.array(scale, float), color, np.array(shadow))


class CharacterModel:
    """Turns poses of N characters into capsule-mesh instances (and back from picks)."""

    def __init__(self, skel: Skeleton, looks: dict[str, Look] | None = None) -> None:
        self.skel = skel
        self.parts = build_parts(skel, looks)
        self._part_frames = np.zeros((self.n_parts, 4, 4))  # joint from part
        self._part_frames[:, :3, :3] = self.parts.rot
        self._part_frames[:, :3, 3] = self.parts.center
        self._part_frames[:, 3, 3] = 1.0
        self._rest = None

    @property
    def n_parts(self) -> int:
        return len(self.parts.names)

    def rest_transforms(self, n: int) -> np.ndarray:
        """(n, J, 4, 4) joint transforms of the rest pose in S_r (cached)."""
        if self._rest is None:
            q = np.zeros((1, self.skel.n_joints, 4))
            q[..., 0] = 1.0
            self._rest = forward_kinematics(self.skel, q)
        return np.broadcast_to(self._rest, (n,) + self._rest.shape[1:])

    def part_poses(self, r: np.ndarray, quat: np.ndarray, joints: np.ndarray | None = None
                   ) -> tuple[np.ndarray, np.ndarray]:
        """World centres (N, P, 3) and rotations (N, P, 3, 3) of every part.

        ``r`` (N,3) and ``quat`` (N,4, w x y z) place S_r in the world; ``joints`` (N,J,4,4)
        are joint transforms in S_r from ``forward_kinematics`` (rest pose when None).
        """
        r = np.asarray(r, float).reshape(-1, 3)
        n = len(r)
        body = rot.to_matrix(np.asarray(quat, float).reshape(n, 4))  # (N,3,3)
        t = self.rest_transforms(n) if joints is None else np.asarray(joints, float)
        tj = t[:, self.parts.joint]  # (N,P,4,4) the frame each part is fixed in, in S_r
        # world from part = world from S_r @ S_r from joint @ joint from part, as one 4x4 chain
        world = np.zeros((n, 1, 4, 4))
        world[:, 0, :3, :3] = body
        world[:, 0, :3, 3] = r
        world[:, 0, 3, 3] = 1.0
        g = world @ tj @ self._part_frames
        centers, rots = g[..., :3, 3], g[..., :3, :3]
        return centers, rots

    def instances(self, r: np.ndarray, quat: np.ndarray, joints: np.ndarray | None = None,
                  ids: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Capsule-mesh instance rows (N*P, 21), owners (N*P, 2): (character, part), and
        which rows cast shadows (N*P,) bool."""
        centers, rots = self.part_poses(r, quat, joints)
        n, p = centers.shape[:2]
        ids = np.arange(n) if ids is None else np.asarray(ids)
        colors = np.empty((n, p, 3), np.float32)
        for k, group in enumerate(self.parts.color):
            colors[:, k] = SHIRTS[ids % len(SHIRTS)] if group == "shirt" else COLORS[group]
        rows = S.instances(rots.reshape(-1, 3, 3), centers.reshape(-1, 3),
                           np.tile(self.parts.scale, (n, 1)), np.tile(self.parts.params, (n, 1)),
                           colors.reshape(-1, 3))
        owners = np.stack([np.repeat(np.arange(n), p), np.tile(np.arange(p), n)], axis=1)
        return rows, owners, np.tile(self.parts.shadow, n)
