"""Vectorised unit-quaternion helpers (x y z w order) on plain arrays.

These run on whole trajectories at once; scipy's ``Rotation`` costs tens of microseconds
per call, which the online estimator cannot afford every control cycle.
"""

from __future__ import annotations

import numpy as np

from articulation._types import FloatArray

IDENTITY = np.array([0.0, 0.0, 0.0, 1.0])


def qmul(a: FloatArray, b: FloatArray) -> FloatArray:
    """Hamilton product ``a * b`` of (..., 4) quaternions (broadcasting)."""
    a = np.asarray(a)
    b = np.asarray(b)
    ax, ay, az, aw = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bx, by, bz, bw = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = aw * bx + ax * bw + ay * bz - az * by
    out[..., 1] = aw * by - ax * bz + ay * bw + az * bx
    out[..., 2] = aw * bz + ax * by - ay * bx + az * bw
    out[..., 3] = aw * bw - ax * bx - ay * by - az * bz
    return out


def qconj(q: FloatArray) -> FloatArray:
    """Conjugate (= inverse for unit quaternions) of (..., 4) quaternions."""
    out = np.array(q, dtype=np.float64, copy=True)
    out[..., :3] *= -1.0
    return out


def qrotate(q: FloatArray, v: FloatArray) -> FloatArray:
    """Rotate (..., 3) vectors ``v`` by (..., 4) unit quaternions ``q`` (broadcasting)."""
    q = np.asarray(q)
    v = np.asarray(v)
    ux, uy, uz, w = q[..., 0:1], q[..., 1:2], q[..., 2:3], q[..., 3:4]
    vx, vy, vz = v[..., 0:1], v[..., 1:2], v[..., 2:3]
    # t = 2 u x v; out = v + w t + u x t (np.cross is slow on small arrays)
    tx = 2.0 * (uy * vz - uz * vy)
    ty = 2.0 * (uz * vx - ux * vz)
    tz = 2.0 * (ux * vy - uy * vx)
    return np.concatenate(
        [
            vx + w * tx + (uy * tz - uz * ty),
            vy + w * ty + (uz * tx - ux * tz),
            vz + w * tz + (ux * ty - uy * tx),
        ],
        axis=-1,
    ).astype(np.float64, copy=False)


def qangle(a: FloatArray, b: FloatArray) -> FloatArray:
    """Shortest rotation angle (radians, [0, pi]) between (..., 4) unit quaternions."""
    dot = np.abs(np.sum(np.asarray(a) * np.asarray(b), axis=-1))
    # 2 atan2(|sin|, |cos|) is accurate near zero, where acos loses half the digits.
    rel = qmul(qconj(a), b)
    s = np.linalg.norm(rel[..., :3], axis=-1)
    return np.asarray(2.0 * np.arctan2(s, dot), dtype=np.float64)


def qlog(q: FloatArray) -> FloatArray:
    """Rotation vectors (..., 3) (axis * angle, angle in [0, pi]) of (..., 4) quaternions."""
    q = np.asarray(q, dtype=np.float64)
    q = np.where(q[..., 3:4] < 0.0, -q, q)
    s = np.linalg.norm(q[..., :3], axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(s, q[..., 3:4])
    # angle / s -> 2 as s -> 0 (first-order series of the exact ratio).
    scale = np.where(s > 1e-12, angle / np.maximum(s, 1e-300), 2.0)
    return np.asarray(q[..., :3] * scale, dtype=np.float64)


def qexp(v: FloatArray) -> FloatArray:
    """Unit quaternions (..., 4) of rotation vectors (..., 3) (radians)."""
    v = np.asarray(v, dtype=np.float64)
    angle = np.linalg.norm(v, axis=-1, keepdims=True)
    half = 0.5 * angle
    scale = np.where(angle > 1e-12, np.sin(half) / np.maximum(angle, 1e-300), 0.5)
    return np.concatenate([v * scale, np.cos(half)], axis=-1)


def qaxis_angle(axis: FloatArray, angle: FloatArray) -> FloatArray:
    """Quaternions (N, 4) of rotations by ``angle`` (N,) about one unit ``axis`` (3,)."""
    half = 0.5 * np.asarray(angle, dtype=np.float64)
    return np.concatenate(
        [np.sin(half)[..., None] * np.asarray(axis), np.cos(half)[..., None]], axis=-1
    )


def qz(angle: FloatArray) -> FloatArray:
    """Quaternions (N, 4) of rotations about z by ``angle`` (N,) radians."""
    half = 0.5 * np.asarray(angle, dtype=np.float64)
    zeros = np.zeros_like(half)
    return np.stack([zeros, zeros, np.sin(half), np.cos(half)], axis=-1)


def qmatrix(q: FloatArray) -> FloatArray:
    """(3, 3) rotation matrix of one unit quaternion (columns = rotated frame axes)."""
    return np.stack([qrotate(q, e) for e in np.eye(3)], axis=-1)


def qfrom_matrix(m: FloatArray) -> FloatArray:
    """Unit quaternion (4,) of a (3, 3) rotation matrix (Shepperd's method)."""
    m = np.asarray(m, dtype=np.float64)
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0.0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, s / 4]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = [s / 4, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s]
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = [(m[0, 1] + m[1, 0]) / s, s / 4, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = [(m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, s / 4, (m[1, 0] - m[0, 1]) / s]
    out = np.array(q)
    return np.asarray(out / np.linalg.norm(out), dtype=np.float64)


def frame_from_z(z: FloatArray, x_hint: FloatArray | None = None) -> FloatArray:
    """Quaternion of a right-handed frame whose z axis is ``z`` and x axis near ``x_hint``."""
    z = np.asarray(z, dtype=np.float64)
    z = z / np.linalg.norm(z)
    if x_hint is not None:
        x = np.asarray(x_hint, dtype=np.float64) - np.dot(x_hint, z) * z
    if x_hint is None or np.linalg.norm(x) < 1e-9:
        helper = np.eye(3)[int(np.argmin(np.abs(z)))]
        x = helper - np.dot(helper, z) * z
    x = x / np.linalg.norm(x)
    y = np.cross(z, x)
    return qfrom_matrix(np.stack([x, y, z], axis=-1))


def qmean(q: FloatArray, weights: FloatArray | None = None) -> FloatArray:
    """Weighted chordal L2 mean of (N, 4) unit quaternions (sign-invariant), (4,)."""
    q = np.asarray(q, dtype=np.float64)
    w = np.ones(len(q)) if weights is None else np.asarray(weights, dtype=np.float64)
    if len(q) == 0 or float(w.sum()) <= 0.0:
        return IDENTITY.copy()
    m = (q * w[:, None]).T @ q
    vals, vecs = np.linalg.eigh(m)
    mean = vecs[:, int(np.argmax(vals))]
    if mean[3] < 0.0:
        mean = -mean
    return np.asarray(mean / np.linalg.norm(mean), dtype=np.float64)


def twist_about_z(q: FloatArray) -> FloatArray:
    """Angle (N,) radians of the swing-twist decomposition's twist about z of (N, 4) quats."""
    q = np.asarray(q)
    return np.asarray(2.0 * np.arctan2(q[..., 2], q[..., 3]), dtype=np.float64)


def wrap_angle(a: FloatArray) -> FloatArray:
    """Angles wrapped into [-pi, pi)."""
    return np.asarray((np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi, dtype=np.float64)
