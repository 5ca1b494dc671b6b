"""Vectorised unit-quaternion helpers, [w, x, y, z] on the last axis, any leading shape.

Shared by the skeleton (forward kinematics), the keyframe interpolation, the controller, the
renderer and the devices' mounts, so that every rotation goes through one set of conventions:
Hamilton product, ``q`` rotates vectors as ``q v q*``, rotation vectors (``log``/``exp``) are
axis * angle.
"""

from __future__ import annotations

import numpy as np


def normalize(q: np.ndarray) -> np.ndarray:
    """Unit length along the last axis."""
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def conj(q: np.ndarray) -> np.ndarray:
    """The inverse of a unit quaternion."""
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a b`` (apply ``b`` first, then ``a``), broadcasting."""
    aw, ax, ay, az = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bw, bx, by, bz = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return np.stack(
        (
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ),
        axis=-1,
    )


def to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of unit quaternions (..., 4)."""
    w, x, y, z = np.moveaxis(q, -1, 0)
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz, wx, wy, wz = x * y, x * z, y * z, w * x, w * y, w * z
    m = np.stack(
        (
            1 - 2 * (yy + zz), 2 * (xy - wz), 2 * (xz + wy),
            2 * (xy + wz), 1 - 2 * (xx + zz), 2 * (yz - wx),
            2 * (xz - wy), 2 * (yz + wx), 1 - 2 * (xx + yy),
        ),
        axis=-1,
    )
    return m.reshape(q.shape[:-1] + (3, 3))


def from_matrix(m: np.ndarray) -> np.ndarray:
    """Unit quaternions (..., 4), w >= 0, of rotation matrices (..., 3, 3), by Shepperd's
    method: each from the largest of its trace and diagonal, so it stays exact everywhere."""
    m = np.asarray(m, dtype=float)
    m00, m01, m02 = m[..., 0, 0], m[..., 0, 1], m[..., 0, 2]
    m10, m11, m12 = m[..., 1, 0], m[..., 1, 1], m[..., 1, 2]
    m20, m21, m22 = m[..., 2, 0], m[..., 2, 1], m[..., 2, 2]
    diag = np.stack((m00 + m11 + m22, m00, m11, m22), axis=-1)
    k = np.argmax(diag, axis=-1)[..., None]
    big = np.stack((1.0 + m00 + m11 + m22, 1.0 + m00 - m11 - m22, 1.0 - m00 + m11 - m22,
                    1.0 - m00 - m11 + m22), axis=-1)
    s = 2.0 * np.sqrt(np.maximum(np.take_along_axis(big, k, axis=-1)[..., 0], 1e-300))
    a, b, c = m21 - m12, m02 - m20, m10 - m01  # 4 w x, 4 w y, 4 w z
    d, e, f = m01 + m10, m02 + m20, m12 + m21  # 4 x y, 4 x z, 4 y z
    cands = np.stack((
        np.stack((0.25 * s, a / s, b / s, c / s), axis=-1),
        np.stack((a / s, 0.25 * s, d / s, e / s), axis=-1),
        np.stack((b / s, d / s, 0.25 * s, f / s), axis=-1),
        np.stack((c / s, e / s, f / s, 0.25 * s), axis=-1),
    ), axis=-2)
    q = np.take_along_axis(cands, k[..., None], axis=-2)[..., 0, :]
    return np.where(q[..., :1] < 0.0, -q, q)


def rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors (..., 3) by unit quaternions (..., 4)."""
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    vx, vy, vz = v[..., 0], v[..., 1], v[..., 2]
    # t = 2 u x v, then v + w t + u x t (u the vector part), written out: np.cross is slow
    tx, ty, tz = 2.0 * (y * vz - z * vy), 2.0 * (z * vx - x * vz), 2.0 * (x * vy - y * vx)
    return np.stack((vx + w * tx + y * tz - z * ty, vy + w * ty + z * tx - x * tz,
                     vz + w * tz + x * ty - y * tx), axis=-1)


def exp(v: np.ndarray) -> np.ndarray:
    """Unit quaternion of a rotation vector (axis * angle in radians), (..., 3) -> (..., 4)."""
    angle = np.linalg.norm(v, axis=-1, keepdims=True)
    half = 0.5 * angle
    # sin(a/2)/a, with its series near 0 so that tiny rotations stay exact to rounding.
    small = angle < 1e-6
    k = np.where(small, 0.5 - angle * angle / 48.0, np.sin(half) / np.where(small, 1.0, angle))
    return np.concatenate((np.cos(half), v * k), axis=-1)


def log(q: np.ndarray) -> np.ndarray:
    """Rotation vector of a unit quaternion, the shortest arc (angle in [0, pi])."""
    q = np.where(q[..., :1] < 0.0, -q, q)
    s = np.linalg.norm(q[..., 1:], axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(s, q[..., :1])
    k = np.where(s < 1e-9, 2.0, angle / np.where(s < 1e-9, 1.0, s))
    return q[..., 1:] * k


def from_axis_angle(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rotation about a unit ``axis`` (3,) by ``angle`` radians (...,) -> (..., 4)."""
    half = 0.5 * np.asarray(angle, dtype=float)[..., None]
    return np.concatenate((np.cos(half), np.sin(half) * np.asarray(axis, dtype=float)), axis=-1)


def from_euler_xyz(deg: np.ndarray) -> np.ndarray:
    """Quaternions of Euler angles in degrees (..., 3), Blender's "XYZ" order.

    The rotation is ``Rz @ Ry @ Rx``: about x first, then y, then z, all about the fixed
    parent axes. An animator typing values from Blender's XYZ Euler fields gets the same pose.
    """
    rad = np.radians(np.asarray(deg, dtype=float))
    qx = from_axis_angle(np.array([1.0, 0.0, 0.0]), rad[..., 0])
    qy = from_axis_angle(np.array([0.0, 1.0, 0.0]), rad[..., 1])
    qz = from_axis_angle(np.array([0.0, 0.0, 1.0]), rad[..., 2])
    return mul(qz, mul(qy, qx))


def to_euler_xyz(q: np.ndarray) -> np.ndarray:
    """Inverse of :func:`from_euler_xyz`, degrees; the y angle is kept in [-90, 90]."""
    m = to_matrix(q)
    sy = np.clip(-m[..., 2, 0], -1.0, 1.0)
    y = np.arcsin(sy)
    x = np.arctan2(m[..., 2, 1], m[..., 2, 2])
    z = np.arctan2(m[..., 1, 0], m[..., 0, 0])
    return np.degrees(np.stack((x, y, z), axis=-1))


def angle_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rotation angle (radians) from ``a`` to ``b``, sign of either quaternion ignored."""
    d = np.abs(np.sum(a * b, axis=-1))
    return 2.0 * np.arccos(np.clip(d, 0.0, 1.0))


def nlerp(a: np.ndarray, b: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Normalised linear blend on the shorter arc; ``t`` broadcasts against (..., 1)."""
    sign = np.where(np.sum(a * b, axis=-1, keepdims=True) < 0.0, -1.0, 1.0)
    return normalize(a + t * (sign * b - a))


def slerp(a: np.ndarray, b: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Spherical linear interpolation on the shorter arc; ``t`` broadcasts against (..., 1)."""
    return mul(a, exp(t * log(mul(conj(a), b))))



def between(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The shortest rotation taking direction ``u`` to direction ``v`` (..., 3) -> (..., 4);
    opposite directions turn half a circle about an axis perpendicular to ``u``."""
    u = u / np.linalg.norm(u, axis=-1, keepdims=True)
    v = v / np.linalg.norm(v, axis=-1, keepdims=True)
    w = 1.0 + np.sum(u * v, axis=-1, keepdims=True)
    axis = np.cross(u, v)
    flip = w[..., 0] < 1e-9
    if np.any(flip):
        other = np.where(np.abs(u[..., :1]) < 0.9, [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
        perp = np.cross(u, other)
        axis = np.where(flip[..., None], perp / np.linalg.norm(perp, axis=-1, keepdims=True),
                        axis)
        w = np.where(flip[..., None], 0.0, w)
    return normalize(np.concatenate((w, axis), axis=-1))
