"""The suite's one geometry module: SO(3), unit quaternions, angle wrapping and the bin-node grid.

- SO(3) in rotation vectors (rad): ``so3_exp`` / ``so3_log`` for any batch shape (..., 3), ``exp1`` and
  ``skew1`` as fast scalar forms for per-bin loops; the right Jacobian ``right_jacobian`` (gtsam's
  ExpmapDerivative) and its inverse ``right_jacobian_inv`` (LogmapDerivative), batched, and
  ``left_jacobian`` (scalar, J_l(w) = J_r(−w)); ``rotate`` (Exp(w)·u) and ``jr_inv_apply``.
- Unit quaternions scalar-last [x, y, z, w] as scipy.spatial.transform (plain-numpy forms, several
  times faster than scipy on 10⁵ rotations), and the component-first (4, ...) forms of the per-sample
  hot paths (``quat_exp_components``, ``quat_mul_components``).
- Angles: one wrap convention, (−π, π] (``wrap_angle``) and (−180°, 180°] (``wrap_deg``).
- The bin-node grid of a record: ``node_indices`` (sample index of each node) and ``node_at``
  (the node at or before a time).

scipy's Rotation and gtsam's Rot3 are the references; the tests check these forms against them.
"""

from __future__ import annotations

import math

import numpy as np

SMALL_ANGLE2 = 1e-10  # θ² (rad²) below which the Exp/Jacobian series replace the closed forms
UNIFORM_HEADING_SIGMA = math.pi / math.sqrt(3.0)  # σ of a heading uniform on the circle (103.9°), rad
UNOBSERVABLE_ABOVE_DEG = 60.0  # a heading 1σ beyond this: the data do not tell heading (reported as uniform)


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
    """Exp map: rotation vectors (..., 3) (rad) → unit quaternions (..., 4) scalar-last; accurate for tiny angles."""
    v = np.asarray(v, dtype=float)
    return np.moveaxis(quat_exp_components(np.moveaxis(v, -1, 0)), 0, -1)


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


def quat_exp_components(th: np.ndarray) -> np.ndarray:
    """Exp of rotation vectors th (3, ...) (rad) as component-first quaternions (4, ...) [x, y, z, w]:
    a Taylor series of cos(θ/2), sin(θ/2)/θ (exact to 1e-19 below 0.1 rad), the closed form above."""
    x = th[0] * th[0]
    x += th[1] * th[1]
    x += th[2] * th[2]
    q = np.empty((4,) + x.shape)
    if x.size and float(x.max()) < 0.01:
        c = _horner(x, (1.0, -1 / 8, 1 / 384, -1 / 46080, 1 / 10321920))  # cos(θ/2), x = θ²
        s = _horner(x, (0.5, -1 / 48, 1 / 3840, -1 / 645120, 1 / 185794560))  # sin(θ/2)/θ
    else:
        a = np.sqrt(x)
        small = a < 1e-4
        c = np.cos(0.5 * a)
        s = np.where(small, 0.5 - x / 48.0, np.sin(0.5 * a) / np.where(small, 1.0, a))
    np.multiply(th, s, out=q[:3])
    q[3] = c
    return q


def _horner(x: np.ndarray, coeffs) -> np.ndarray:
    """Σ coeffs[i]·x^i, in place on one new array."""
    out = x * coeffs[-1]
    for a in coeffs[-2:0:-1]:
        out += a
        out *= x
    out += coeffs[0]
    return out


# --- SO(3) in rotation vectors ------------------------------------------------------------------------
def _exp_coefficients(th2):
    """sin θ/θ and (1 − cos θ)/θ² at θ² (any shape), with their series below SMALL_ANGLE2."""
    small = th2 < SMALL_ANGLE2
    th = np.sqrt(np.where(small, 1.0, th2))
    a = np.where(small, 1.0 - th2 / 6.0, np.sin(th) / th)
    b = np.where(small, 0.5 - th2 / 24.0, (1.0 - np.cos(th)) / (th * th))
    return a, b


def so3_exp(w):
    """Exp of rotation vectors (..., 3) → (..., 3, 3), Rodrigues with series near zero."""
    w = np.asarray(w, dtype=float)
    x, y, z = w[..., 0], w[..., 1], w[..., 2]
    xx, yy, zz = x * x, y * y, z * z
    a, b = _exp_coefficients(xx + yy + zz)
    xy, xz, yz = b * x * y, b * x * z, b * y * z
    ax, ay, az = a * x, a * y, a * z
    R = np.empty(w.shape[:-1] + (3, 3))
    R[..., 0, 0] = 1.0 - b * (yy + zz)
    R[..., 0, 1] = xy - az
    R[..., 0, 2] = xz + ay
    R[..., 1, 0] = xy + az
    R[..., 1, 1] = 1.0 - b * (xx + zz)
    R[..., 1, 2] = yz - ax
    R[..., 2, 0] = xz - ay
    R[..., 2, 1] = yz + ax
    R[..., 2, 2] = 1.0 - b * (xx + yy)
    return R


def exp1(w) -> np.ndarray:
    """Exp of one rotation vector (3,) → (3, 3): the scalar form of ``so3_exp`` for per-bin loops."""
    x, y, z = float(w[0]), float(w[1]), float(w[2])
    th2 = x * x + y * y + z * z
    if th2 < SMALL_ANGLE2:
        a, b = 1.0 - th2 / 6.0, 0.5 - th2 / 24.0
    else:
        th = math.sqrt(th2)
        a, b = math.sin(th) / th, (1.0 - math.cos(th)) / th2
    xx, yy, zz, xy, xz, yz = x * x, y * y, z * z, x * y, x * z, y * z
    return np.array(
        [
            [1.0 - b * (yy + zz), b * xy - a * z, b * xz + a * y],
            [b * xy + a * z, 1.0 - b * (xx + zz), b * yz - a * x],
            [b * xz - a * y, b * yz + a * x, 1.0 - b * (xx + yy)],
        ]
    )


def so3_log(R):
    """Log of rotation matrices (..., 3, 3) → rotation vectors (..., 3), principal (|θ| ≤ π), accurate at
    small angles (θ = atan2(|v|, (tr − 1)/2) from the skew part v) and stable near π."""
    R = np.asarray(R, dtype=float)
    tr = np.clip((np.trace(R, axis1=-2, axis2=-1) - 1.0) * 0.5, -1.0, 1.0)
    v = 0.5 * np.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], -1)
    s = np.linalg.norm(v, axis=-1)
    th = np.arctan2(s, tr)
    small = s < 1e-7
    k = np.where(small, 1.0 + th**2 / 6.0, th / np.where(small, 1.0, s))
    out = v * k[..., None]
    near_pi = small & (tr < 0.0)
    if np.any(near_pi):  # θ ≈ π: axis from the symmetric part
        Rp = R[near_pi]
        B = 0.5 * (Rp + np.swapaxes(Rp, -1, -2)) - tr[near_pi][:, None, None] * np.eye(3)  # (1 − cos θ)·n nᵀ
        i = np.argmax(np.diagonal(B, axis1=-2, axis2=-1), axis=-1)
        n = B[np.arange(i.size), :, i]
        n = n / np.linalg.norm(n, axis=-1, keepdims=True)
        vp = v[near_pi]
        sign = np.where(np.einsum("...i,...i->...", n, vp) < 0, -1.0, 1.0)
        out[near_pi] = n * (sign * th[near_pi])[..., None]
    return out


def skew1(v) -> np.ndarray:
    """[v]× of one 3-vector: the scalar form of ``skew`` for per-bin loops."""
    x, y, z = float(v[0]), float(v[1]), float(v[2])
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def right_jacobian(w) -> np.ndarray:
    """Right Jacobian J_r(w) of Exp (gtsam's ExpmapDerivative): Exp(w + δ) ≈ Exp(w)·Exp(J_r(w)·δ), (..., 3) → (..., 3, 3)."""
    w = np.asarray(w, dtype=float)
    t2 = np.einsum("...i,...i->...", w, w)
    small = t2 < SMALL_ANGLE2
    ts = np.sqrt(np.where(small, 1.0, t2))
    a = np.where(small, 0.5 - t2 / 24.0, (1.0 - np.cos(ts)) / ts**2)
    b = np.where(small, 1.0 / 6.0 - t2 / 120.0, (ts - np.sin(ts)) / ts**3)
    W = skew(w)
    return np.eye(3) - a[..., None, None] * W + b[..., None, None] * (W @ W)


def right_jacobian_inv(w) -> np.ndarray:
    """Inverse right Jacobian J_r⁻¹(w) (gtsam's LogmapDerivative), (..., 3) → (..., 3, 3)."""
    w = np.asarray(w, dtype=float)
    t2 = np.einsum("...i,...i->...", w, w)
    small = t2 < SMALL_ANGLE2
    ts = np.sqrt(np.where(small, 1.0, t2))
    c = np.where(small, 1.0 / 12.0 + t2 / 720.0, 1.0 / ts**2 - (1.0 + np.cos(ts)) / (2.0 * ts * np.sin(ts)))
    W = skew(w)
    return np.eye(3) + 0.5 * W + c[..., None, None] * (W @ W)


def left_jacobian(w) -> np.ndarray:
    """Left Jacobian of Exp at one rotation vector (3,): Exp(w + δ) ≈ Exp(J_l(w)·δ)·Exp(w); J_l(w) = J_r(−w)."""
    W = skew1(w)
    th2 = float(w[0] * w[0] + w[1] * w[1] + w[2] * w[2])
    if th2 < SMALL_ANGLE2:
        return np.eye(3) + 0.5 * W + W @ W / 6.0
    th = math.sqrt(th2)
    return np.eye(3) + (1.0 - math.cos(th)) / th2 * W + (th - math.sin(th)) / (th2 * th) * (W @ W)


def cross(a, b):
    """Row-wise cross products of (m, 3) arrays (either may be one (3,) vector)."""
    out = np.empty(a.shape if a.ndim >= b.ndim else b.shape)
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def rotate(w, u):
    """Exp(w_i)·u for rotation vectors w (m, 3) and one vector u (3,) (vector Rodrigues)."""
    a, b = _exp_coefficients((w * w).sum(-1))
    wu = cross(w, u)
    return u + a[:, None] * wu + b[:, None] * cross(w, wu)


def jr_inv_apply(a, v):
    """J_r⁻¹(a_i)·v_i row-wise (m, 3): Log(Exp(a)·Exp(v)) ≈ a + J_r⁻¹(a)·v for small v."""
    th2 = (a * a).sum(-1)
    small = th2 < 1e-6
    th = np.sqrt(np.where(small, 1.0, th2))
    c = np.where(small, 1.0 / 12.0 + th2 / 720.0, 1.0 / (th * th) - (1.0 + np.cos(th)) / (2.0 * th * np.sin(th)))[:, None]
    av = cross(a, v)
    return v + 0.5 * av + c * cross(a, av)


def wrap_rotvec(v):
    """Rotation vectors (..., 3) mapped to the principal ball |θ| ≤ π (same rotation)."""
    v = np.asarray(v, dtype=float)
    th2 = (v * v).sum(-1)
    if th2.max(initial=0.0) <= np.pi**2:
        return v
    th = np.sqrt(th2)[..., None]
    thw = np.mod(th + np.pi, 2.0 * np.pi) - np.pi
    return np.where(th > np.pi, v * (thw / np.where(th > 0, th, 1.0)), v)


# --- angles ---------------------------------------------------------------------------------------------
def wrap_angle(a):
    """Wrap radians to (−π, π]."""
    a = np.asarray(a, dtype=float)
    w = np.mod(a + np.pi, 2.0 * np.pi) - np.pi
    return np.where(w == -np.pi, np.pi, w)


def wrap_deg(a):
    """Wrap degrees to (−180°, 180°]."""
    a = np.asarray(a, dtype=float)
    w = np.mod(a + 180.0, 360.0) - 180.0
    return np.where(w == -180.0, 180.0, w)


# --- the bin-node grid ----------------------------------------------------------------------------------
def node_indices(n: int, rate_hz: float, bin_s: float) -> np.ndarray:
    """Sample indices of the bin nodes of an n-sample record: every round(bin_s·rate) samples, plus the last."""
    m = max(1, int(round(bin_s * rate_hz)))
    nodes = np.arange(0, n, m)
    if nodes[-1] != n - 1:
        nodes = np.append(nodes, n - 1)
    return nodes


def node_at(node_time: np.ndarray, times, first: int = 0) -> np.ndarray:
    """Index of the last node at or before each time (s), clipped to [first, last node] (int array)."""
    k = np.searchsorted(node_time, np.asarray(times, dtype=float) + 1e-9, side="right") - 1
    return np.clip(k, first, node_time.size - 1).astype(int)
