"""The character's skeleton and its forward kinematics in the rigid body's frame S_r.

The pose of paper §5 is displayed in S_r (§5.1): the skeleton's root hangs at a fixed offset
from the centre of mass, and every joint's transform is computed in S_r, so the renderer only
multiplies by the rigid body's world transform (r, quat) to draw the character. The rest pose
(all local rotations identity) stands upright with the soles at y = -com_height.

The skeleton lives in ``configs/skeleton.toml`` (rest positions in metres above the soles,
which is how one measures a character) and is turned into parent-relative offsets here. Beside
the joints it names surface points (heels, toe tips, hand tips: where the body meets the floor)
and limbs (two-bone chains that end in a foot or a hand), which the display layer
(:mod:`sim.display`) grounds and plants.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from common import rotations as rot
from common.configfile import load_toml, resolve_config
from common.errors import ConfigError

LIMB_KINDS = ("foot", "hand")


@dataclass(frozen=True)
class SurfacePoint:
    """A point fixed in a joint's frame: ``offset`` from the joint, in its rest frame."""

    name: str
    joint: int
    offset: np.ndarray


@dataclass(frozen=True)
class Limb:
    """A two-bone chain ``upper -> mid -> end`` (hip, knee, ankle; shoulder, elbow, wrist).

    ``hinge`` is the mid joint's local axis about which a positive rotation closes the limb
    (the knee's +x, the elbow's -x); ``contacts`` index the skeleton's point table
    (:meth:`Skeleton.point_names`): the points that touch the floor when it supports.
    """

    name: str
    kind: str  # one of LIMB_KINDS
    upper: int
    mid: int
    end: int
    hinge: np.ndarray
    contacts: tuple[int, ...]


@dataclass
class Skeleton:
    """Joint hierarchy with rest offsets; joints are ordered parents first.

    ``offsets[j]`` is joint j's rest position relative to its parent, in the parent's rest
    frame (every rest frame is aligned with S_r); for the root it is relative to the centre
    of mass. ``radius[j]`` is the drawing thickness of the bone from ``parents[j]`` to ``j``
    (for the root, of a sphere around it).
    """

    names: list[str]
    parents: np.ndarray
    offsets: np.ndarray
    radius: np.ndarray
    com_height: float
    height: float = 1.5
    source: str = ""
    surface: list[SurfacePoint] = field(default_factory=list)
    limbs: list[Limb] = field(default_factory=list)
    _index: dict[str, int] = field(default_factory=dict, repr=False, compare=False)
    _levels: list[np.ndarray] = field(default_factory=list, repr=False, compare=False)

    def __post_init__(self) -> None:
        self._index = {n: i for i, n in enumerate(self.names)}
        depth = np.zeros(len(self.names), dtype=int)
        for j, p in enumerate(self.parents):
            if p >= j and p != -1:
                raise ValueError(f"joint {self.names[j]!r} comes before its parent")
            depth[j] = 0 if p < 0 else depth[p] + 1
        self._levels = [np.flatnonzero(depth == d) for d in range(depth.max() + 1)]

    @property
    def n_joints(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        """Joint number of ``name``; KeyError names the joint."""
        try:
            return self._index[name]
        except KeyError:
            raise KeyError(f"no joint {name!r} in the skeleton") from None

    def rest_positions(self) -> np.ndarray:
        """(J, 3) joint positions of the rest pose in S_r."""
        return forward_kinematics(self, rest_quats(self, 1))[0, :, :3, 3]

    def bones(self) -> list[tuple[int, int]]:
        """(parent, child) pairs, one per non-root joint: what a renderer draws as capsules."""
        return [(int(p), j) for j, p in enumerate(self.parents) if p >= 0]

    @property
    def point_names(self) -> list[str]:
        """The point table: every joint, then the surface points (what ``pose --positions``
        writes and the display layer measures)."""
        return self.names + [s.name for s in self.surface]

    def point_index(self, name: str) -> int:
        try:
            return self.point_names.index(name)
        except ValueError:
            raise KeyError(f"no joint or surface point {name!r} in the skeleton") from None

    def clearance(self) -> np.ndarray:
        """(P,) how far each point of the table must stay above the floor so that the body
        drawn around it does not sink: a joint's thickest bone (the one ending there or one
        starting there); 0 for surface points, which lie on the skin already."""
        c = self.radius.copy()
        for p, j in self.bones():
            c[p] = max(c[p], self.radius[j])
        return np.concatenate([c, np.zeros(len(self.surface))])


def rest_quats(skel: Skeleton, n: int) -> np.ndarray:
    """(n, J, 4) identity rotations: the rest pose for n characters."""
    q = np.zeros((n, skel.n_joints, 4))
    q[..., 0] = 1.0
    return q


def load_skeleton(path: str | Path | None = None) -> Skeleton:
    """Read a skeleton TOML (``configs/skeleton.toml`` by default); errors name file and key."""
    p = resolve_config(path, "skeleton.toml")
    root = load_toml(p)
    height = root.float("height", 1.5, min=0.1, max=10.0)
    com_height = root.float("com_height", min=0.0, max=height, min_exclusive=True)
    names: list[str] = []
    parents: list[int] = []
    at: list[tuple[float, ...]] = []
    radius: list[float] = []
    for sec in root.tables("joint"):
        name = sec.str("name")
        if name in names:
            raise sec.error("name", "joint defined twice")
        parent = sec.str("parent", "")
        if parent and parent not in names:
            raise sec.error("parent", "unknown joint (parents must be listed before children)")
        if not parent and names:
            raise sec.error("name", "only the first joint may have no parent")
        names.append(name)
        parents.append(names.index(parent) if parent else -1)
        at.append(sec.vector("at", 3))
        radius.append(sec.float("radius", min=0.0, min_exclusive=True, max=1.0))
        sec.check_unknown()
    if not names:
        raise ConfigError(f"{p}: no [[joint]] tables")
    pos = np.array(at)
    par = np.array(parents)
    offsets = pos - np.where(par[:, None] >= 0, pos[np.maximum(par, 0)], [0.0, com_height, 0.0])
    surface = []
    for sec in root.tables("point"):
        name = sec.str("name")
        if name in names or any(x.name == name for x in surface):
            raise sec.error("name", "a joint or point of this name is already defined")
        j = _joint_named(sec, "joint", names)
        surface.append(SurfacePoint(name, j, np.array(sec.vector("at", 3)) - pos[j]))
        sec.check_unknown()
    skel = Skeleton(names, par, offsets, np.array(radius), com_height, height, str(p), surface)
    for sec in root.tables("limb"):
        skel.limbs.append(_limb(sec, skel))
    root.check_unknown()
    return skel


def _joint_named(sec, key: str, names: list[str]) -> int:
    name = sec.str(key)
    if name not in names:
        raise sec.error(key, "unknown joint")
    return names.index(name)


def _limb(sec, skel: Skeleton) -> Limb:
    """One [[limb]]: a chain upper -> mid -> end of parent and child joints."""
    name = sec.str("name")
    if any(limb.name == name for limb in skel.limbs):
        raise sec.error("name", "a limb of this name is already defined")
    kind = sec.str("kind", choices=LIMB_KINDS)
    upper, mid, end = (_joint_named(sec, k, skel.names) for k in ("upper", "mid", "end"))
    if skel.parents[mid] != upper or skel.parents[end] != mid:
        raise sec.error("end", "upper, mid and end must be parent and child in turn")
    hinge = np.array(sec.vector("hinge", 3))
    if not np.linalg.norm(hinge) > 0:
        raise sec.error("hinge", "must be a non-zero axis")
    points = skel.point_names
    contacts = sec._get("contacts", [])  # a list of names: no typed getter for it
    if not isinstance(contacts, list) or not contacts or not all(c in points for c in contacts):
        raise sec.error("contacts", "must list joints or surface points of the skeleton")
    sec.check_unknown()
    return Limb(name, kind, upper, mid, end, hinge / np.linalg.norm(hinge),
                tuple(points.index(c) for c in contacts))


def forward_kinematics(skel: Skeleton, quats: np.ndarray) -> np.ndarray:
    """Every joint's transform in S_r: (N, J, 4, 4) from local rotations (N, J, 4) [w,x,y,z].

    Joint j's frame is ``T(parent) @ translate(offsets[j]) @ rotate(quats[:, j])``
    (:func:`world_pose` with S_r at the origin).
    """
    q = np.asarray(quats, dtype=float)
    if q.ndim != 3 or q.shape[1:] != (skel.n_joints, 4):
        raise ValueError(f"quats must be (N, {skel.n_joints}, 4), got {q.shape}")
    n = q.shape[0]
    world_r, world_p = world_pose(skel, np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)),
                                  np.zeros((n, 3)), q)
    return transforms(world_r, world_p)


def transforms(world_r: np.ndarray, world_p: np.ndarray) -> np.ndarray:
    """(N, J, 4, 4) homogeneous transforms of rotations (N, J, 3, 3) and positions (N, J, 3)."""
    out = np.zeros(world_r.shape[:-2] + (4, 4))
    out[..., :3, :3] = world_r
    out[..., :3, 3] = world_p
    out[..., 3, 3] = 1.0
    return out


def world_pose(skel: Skeleton, root_q: np.ndarray, root_p: np.ndarray, quats: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
    """Every joint's world rotation (N, J, 3, 3) and position (N, J, 3) for local rotations
    ``quats`` (N, J, 4) with S_r placed at ``root_p`` (N, 3) turned by ``root_q`` (N, 4).

    The loop runs over depth levels of the hierarchy (all joints of one depth at once), never
    over characters.
    """
    n = quats.shape[0]
    local = rot.to_matrix(quats)
    root = rot.to_matrix(np.asarray(root_q, dtype=float))[:, None]
    world_r = np.empty_like(local)
    world_p = np.empty((n, skel.n_joints, 3))
    for level in skel._levels:
        par = skel.parents[level]
        if par[0] < 0:  # the root level: the root alone, attached to S_r itself
            world_r[:, level] = root @ local[:, level]
            world_p[:, level] = root_p[:, None] + (root @ skel.offsets[level][..., None])[..., 0]
            continue
        pr = world_r[:, par]
        world_r[:, level] = pr @ local[:, level]
        world_p[:, level] = world_p[:, par] + (pr @ skel.offsets[level][..., None])[..., 0]
    return world_r, world_p


def point_positions(skel: Skeleton, world_r: np.ndarray, world_p: np.ndarray) -> np.ndarray:
    """(N, P, 3) world positions of the point table (joints, then surface points)."""
    if not skel.surface:
        return world_p
    j = np.array([s.joint for s in skel.surface])
    off = np.array([s.offset for s in skel.surface])
    return np.concatenate([world_p, world_p[:, j] + (world_r[:, j] @ off[..., None])[..., 0]],
                          axis=1)
