"""Analytic two-bone inverse kinematics (hip-knee-ankle, shoulder-elbow-wrist), vectorised.

The game engines' foot IK: the law of cosines gives the mid joint's angle for the distance to
the target, the mid joint turns about its own hinge (so a knee only ever bends the way a knee
does), then the upper joint swings the shortest way so that the end lands on the target. Out
of reach, the limb straightens and points at the target. Rows are (character, limb) pairs, each
solved on its own, so the legs and arms of many characters are one call.
"""

from __future__ import annotations

import numpy as np

from common import rotations as rot
from sim.skeleton import Limb, Skeleton

REACH = 0.9995  # of the full length: a limb never quite straightens (the solution stays smooth)


def limb_lengths(skel: Skeleton, limbs: list[Limb]) -> tuple[np.ndarray, np.ndarray]:
    """(L,) upper and lower bone lengths of each limb."""
    upper = np.array([np.linalg.norm(skel.offsets[lb.mid]) for lb in limbs])
    lower = np.array([np.linalg.norm(skel.offsets[lb.end]) for lb in limbs])
    return upper, lower


def solve(skel: Skeleton, limbs: list[Limb], local: np.ndarray, world_r: np.ndarray,
          world_p: np.ndarray, rows: np.ndarray, target: np.ndarray,
          end_world: np.ndarray | None = None, turn: np.ndarray | None = None) -> np.ndarray:
    """Local rotations (N, J, 4) with the end joints of ``rows`` moved to ``target``.

    ``local`` (N, J, 4) and the world pose it gives, ``world_r`` (N, J, 3, 3) and ``world_p``
    (N, J, 3); ``rows`` (M, 2) (character, limb index); ``target`` (M, 3) world positions of
    the end joints; ``end_world`` (M, 3, 3) world rotations the end joints of the rows where
    ``turn`` (M,) is true are given (a flat foot); the others keep their local rotation.
    Nothing else changes.
    """
    out = local.copy()
    if len(rows) == 0:
        return out
    n_i, l_i = rows[:, 0], rows[:, 1]
    up = np.array([lb.upper for lb in limbs])[l_i]
    mid = np.array([lb.mid for lb in limbs])[l_i]
    end = np.array([lb.end for lb in limbs])[l_i]
    hinge = np.array([lb.hinge for lb in limbs])[l_i]
    a, b, c = world_p[n_i, up], world_p[n_i, mid], world_p[n_i, end]
    rp, ru, rm = world_r[n_i, skel.parents[up]], world_r[n_i, up], world_r[n_i, mid]
    l1 = np.linalg.norm(b - a, axis=1)
    l2 = np.linalg.norm(c - b, axis=1)
    to_t = target - a
    d = np.clip(np.linalg.norm(to_t, axis=1), np.abs(l1 - l2) + 1e-6, (l1 + l2) * REACH)
    # The mid joint opens or closes in the plane its bones make when it is bent the way its
    # hinge bends (exact); straight or bent backward, about the hinge itself, by the signed
    # angle between the bones, so it never flips.
    ba, bc = a - b, c - b
    cur = np.arccos(np.clip(_dot(ba, bc) / (l1 * l2), -1.0, 1.0))  # interior angle
    want = np.arccos(np.clip((l1 * l1 + l2 * l2 - d * d) / (2.0 * l1 * l2), -1.0, 1.0))
    opening = -(rm @ hinge[..., None])[..., 0]
    plane = _cross(ba, bc)
    norm = np.linalg.norm(plane, axis=1)
    right_way = (norm > 1e-3 * l1 * l2) & (_dot(plane, opening) > 0.0)
    u1, u2 = -ba / l1[:, None], bc / l2[:, None]
    bent = np.arctan2(-_dot(_cross(u1, u2), opening), _dot(u1, u2))  # how far it is closed
    axis = np.where(right_way[:, None], plane / np.maximum(norm, 1e-12)[:, None], opening)
    bend = axis_angle_matrix(axis, np.where(right_way, want - cur, (np.pi - want) - bent)
                             * np.where(right_way, 1.0, -1.0))
    rm2 = bend @ rm
    c2 = b + (bend @ bc[..., None])[..., 0]
    # Swing the upper joint the shortest way from where the end is now to the target.
    toward = np.where(np.linalg.norm(to_t, axis=1, keepdims=True) > 1e-9, to_t, c2 - a)
    swing = rot.to_matrix(rot.between(c2 - a, toward))
    ru2 = swing @ ru
    rm3 = swing @ rm2
    new = [np.swapaxes(rp, -1, -2) @ ru2, np.swapaxes(ru2, -1, -2) @ rm3]
    if end_world is not None:
        new.append(np.swapaxes(rm3, -1, -2) @ end_world)
    q = rot.from_matrix(np.stack(new, axis=1))
    for k, j in enumerate((up, mid, end)[:len(new)]):
        # keep each joint's quaternion on the side of the keyframes' (no sign flips over time)
        old = out[n_i, j]
        qk = np.where(_dot(q[:, k], old)[:, None] < 0.0, -q[:, k], q[:, k])
        if k == 2 and turn is not None:
            qk = np.where(turn[:, None], qk, old)
        out[n_i, j] = qk
    return out


def axis_angle_matrix(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rotation matrices (M, 3, 3) about unit axes (M, 3) by angles (M,) (Rodrigues)."""
    x, y, z = axis[:, 0], axis[:, 1], axis[:, 2]
    zero = np.zeros_like(x)
    k = np.stack((zero, -z, y, z, zero, -x, -y, x, zero), axis=1).reshape(-1, 3, 3)
    s, c = np.sin(angle)[:, None, None], np.cos(angle)[:, None, None]
    return np.eye(3) + s * k + (1.0 - c) * (k @ k)


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.sum(a * b, axis=-1)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.stack((a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1], a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
                     a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]), axis=1)
