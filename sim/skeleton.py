"""The character's skeleton and its forward kinematics in the rigid body's frame S_r.

The pose of paper §5 is displayed in S_r (§5.1): the skeleton's root hangs at a fixed offset
from the centre of mass, and every joint's transform is computed in S_r, so the renderer only
multiplies by the rigid body's world transform (r, quat) to draw the character. The rest pose
(all local rotations identity) stands upright with the soles at y = -com_height.

The skeleton lives in ``configs/skeleton.toml`` (rest positions in metres above the soles,
which is how one measures a character) and is turned into parent-relative offsets here.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from common import rotations as rot
from common.configfile import load_toml, resolve_config
from common.errors import ConfigError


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
    root.check_unknown()
    if not names:
        raise ConfigError(f"{p}: no [[joint]] tables")
    pos = np.array(at)
    par = np.array(parents)
    offsets = pos - np.where(par[:, None] >= 0, pos[np.maximum(par, 0)], [0.0, com_height, 0.0])
    return Skeleton(names, par, offsets, np.array(radius), com_height, height, str(p))


def forward_kinematics(skel: Skeleton, quats: np.ndarray) -> np.ndarray:
    """Every joint's transform in S_r: (N, J, 4, 4) from local rotations (N, J, 4) [w,x,y,z].

    Joint j's frame is ``T(parent) @ translate(offsets[j]) @ rotate(quats[:, j])``; the loop
    runs over depth levels of the hierarchy (all joints of one depth at once), never over
    characters.
    """
    q = np.asarray(quats, dtype=float)
    if q.ndim != 3 or q.shape[1:] != (skel.n_joints, 4):
        raise ValueError(f"quats must be (N, {skel.n_joints}, 4), got {q.shape}")
    n = q.shape[0]
    local = rot.to_matrix(q)
    world_r = np.empty_like(local)
    world_p = np.empty((n, skel.n_joints, 3))
    for level in skel._levels:
        par = skel.parents[level]
        if par[0] < 0:  # the root level: the root alone, attached to S_r itself
            world_r[:, level] = local[:, level]
            world_p[:, level] = skel.offsets[level]
            continue
        pr = world_r[:, par]
        world_r[:, level] = pr @ local[:, level]
        world_p[:, level] = world_p[:, par] + np.einsum("njab,jb->nja", pr, skel.offsets[level])
    out = np.zeros((n, skel.n_joints, 4, 4))
    out[..., :3, :3] = world_r
    out[..., :3, 3] = world_p
    out[..., 3, 3] = 1.0
    return out
