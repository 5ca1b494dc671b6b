"""A reaction as skeletal animation: what ``interact export gltf|bvh`` writes.

A :class:`Clip` is one character's displayed motion sampled at frame times: the rigid
body's frame S_r in the world (``r``, ``quat``), the skeleton's root (pelvis) position in
S_r (its rest offset, moved by any layer that moves the pelvis) and every joint's local
rotation. World joint transforms are ``T(r) R(quat) T(root) R(q_root) …`` down the
skeleton, exactly as the renderer places them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from common import rotations as rot
from sim.skeleton import Skeleton, forward_kinematics


@dataclass
class Clip:
    """``t`` (F,) s from the clip's start; ``r`` (F, 3), ``quat`` (F, 4) world-from-S_r;
    ``root`` (F, 3) the root joint's position in S_r; ``joints`` (F, J, 4) local rotations
    [w, x, y, z]."""

    name: str
    t: np.ndarray
    r: np.ndarray
    quat: np.ndarray
    root: np.ndarray
    joints: np.ndarray

    @property
    def frames(self) -> int:
        return len(self.t)

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0]) if len(self.t) else 0.0


def world_transforms(skel: Skeleton, clip: Clip) -> np.ndarray:
    """(F, J, 4, 4) world transforms of every joint in every frame."""
    local = forward_kinematics(skel, clip.joints)  # root at its rest offset in S_r
    local[..., :3, 3] += (clip.root - skel.offsets[0])[:, None, :]
    body = np.zeros((clip.frames, 1, 4, 4))
    body[:, 0, :3, :3] = rot.to_matrix(clip.quat)
    body[:, 0, :3, 3] = clip.r
    body[:, 0, 3, 3] = 1.0
    return body @ local
