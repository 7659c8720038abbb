"""Vectorised unit-quaternion helpers (scalar-last [x, y, z, w], as scipy.spatial.transform).

scipy's Rotation is the reference; these plain-numpy forms are used on per-sample hot paths, where
they are several times faster on 10⁵ rotations. Tests check them against scipy.
"""

from __future__ import annotations

import numpy as np


def skew(v) -> np.ndarray:
    """[v]× for vectors (..., 3): the matrix with [v]×·w = v × w."""
    v = np.asarray(v, dtype=float)
    W = np.zeros(v.shape[:-1] + (3, 3))
    W[..., 0, 1], W[..., 0, 2] = -v[..., 2], v[..., 1]
    W[..., 1, 0], W[..., 1, 2] = v[..., 2], -v[..., 0]
    W[..., 2, 0], W[..., 2, 1] = -v[..., 1], v[..., 0]
    return W


def across(f: np.ndarray) -> np.ndarray:
    """(K, 2, 3) orthonormal bases of the planes perpendicular to f (K, 3)."""
    n = f / np.linalg.norm(f, axis=-1, keepdims=True)
    a = np.where((np.abs(n[:, 0]) < 0.9)[:, None], np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0]))
    e1 = np.cross(n, a)
    e1 /= np.linalg.norm(e1, axis=-1, keepdims=True)
    return np.stack([e1, np.cross(n, e1)], axis=1)


def quat_from_euler_zyx(roll, pitch, yaw) -> np.ndarray:
    """q(C_nb) for ZYX Euler angles (yaw about z, then pitch about y, then roll about x)."""
    cr, sr = np.cos(0.5 * np.asarray(roll)), np.sin(0.5 * np.asarray(roll))
    cp, sp = np.cos(0.5 * np.asarray(pitch)), np.sin(0.5 * np.asarray(pitch))
    cy, sy = np.cos(0.5 * np.asarray(yaw)), np.sin(0.5 * np.asarray(yaw))
    return np.stack(
        [
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy,
        ],
        axis=-1,
    )


def quat_mul_components(p, q, out=None) -> np.ndarray:
    """Hamilton product p ⊗ q of component-first quaternions: p, q each four arrays or scalars
    [x, y, z, w] (broadcasting), e.g. (4, ...) arrays. → (4, ...), written into ``out`` if given."""
    px, py, pz, pw = p
    qx, qy, qz, qw = q
    if out is None:
        out = np.empty((4,) + np.broadcast_shapes(np.shape(px), np.shape(qx)))
    out[0] = pw * qx + px * qw + py * qz - pz * qy
    out[1] = pw * qy - px * qz + py * qw + pz * qx
    out[2] = pw * qz + px * qy - py * qx + pz * qw
    out[3] = pw * qw - px * qx - py * qy - pz * qz
    return out


def quat_mul(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Hamilton product p ⊗ q (rotation p then q in the body: C_p · C_q), scalar-last (..., 4)."""
    return np.moveaxis(quat_mul_components(np.moveaxis(np.asarray(p), -1, 0), np.moveaxis(np.asarray(q), -1, 0)), 0, -1)


def quat_from_rotvec(v: np.ndarray) -> np.ndarray:
    """Exp map: rotation vector (rad) → unit quaternion; accurate for tiny angles."""
    v = np.asarray(v, dtype=float)
    th = np.linalg.norm(v, axis=-1)
    half = 0.5 * th
    # sin(θ/2)/θ with a Taylor series near zero
    small = th < 1e-4
    k = np.where(small, 0.5 - th**2 / 48.0, np.sin(half) / np.where(small, 1.0, th))
    return np.concatenate([v * k[..., None], np.cos(half)[..., None]], axis=-1)


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    x, y, z, w = np.moveaxis(np.asarray(q, dtype=float), -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], axis=-1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], axis=-1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], axis=-1),
        ],
        axis=-2,
    )
