"""The gyro chain: node attitudes on which every gyro factor of the spatial graph is zero.

Exact compensation (graph frame: the navigation frame frozen at t0) R_k = R_0·Q_k(b_g), Q_k the product
of the bias-corrected preintegrals ΔR_i·Exp(J_i·(b_g − b̂)); zeroth order (navigation frame)
R_{k+1} = R_k·Exp(θ_k − Δt_k·R_kᵀ·ω_ie^n), θ_k = Log(ΔR_k·Exp(J_k·(b_g − b̂))), the paper's eq. 14.
Shared by the smoothers' initial values (``spatial_graph``) and the rigid reduction (``rigid``).
Units: rad, rad/s, s.

Two kernels, as for the preintegration: ``"compiled"`` (the default, what the estimators use) runs each
recursion as a loop over the bins in compiled code (``estimators._chain_recursions``, Cython);
``"numpy"`` vectorises it over the bins (log-depth products; the zeroth-order chain by sweeps to a
fixed point). ``tests/test_chain_kernels.py`` holds the two to each other.
"""

from __future__ import annotations

import numpy as np

from northbench.scenarios.geometry import SMALL_ANGLE2, so3_exp
from northbench.scenarios.measurement import zeroth_order_earth_rotation

from .kernels import _chain_recursions  # through kernels.load: refused unless built from its .pyx

KERNELS = ("compiled", "numpy")


def _check(kernel: str) -> None:
    if kernel not in KERNELS:
        raise ValueError(f"chain: kernel {kernel!r} is not one of {', '.join(KERNELS)}")


def _batched(x: np.ndarray, trailing: int) -> np.ndarray:
    """x as a C-contiguous float array with its leading dimensions folded into one."""
    x = np.asarray(x, dtype=float)
    lead = int(np.prod(x.shape[: x.ndim - trailing], dtype=np.int64))
    return np.ascontiguousarray(x.reshape((lead,) + x.shape[x.ndim - trailing :]))


def prefix_products(A: np.ndarray, kernel: str = "compiled") -> np.ndarray:
    """Q_0 = I, Q_{k+1} = Q_k·A_k for (..., K, 3, 3) → (..., K+1, 3, 3)."""
    _check(kernel)
    A = np.asarray(A, dtype=float)
    if kernel == "compiled":
        a = _batched(A, 3)
        Q = np.empty((a.shape[0], a.shape[1] + 1, 3, 3))
        _chain_recursions.prefix(a, Q)
        return Q.reshape(A.shape[:-3] + (A.shape[-3] + 1, 3, 3))
    eye = np.broadcast_to(np.eye(3), A.shape[:-3] + (1, 3, 3))
    Q = np.concatenate([eye, A], axis=-3)
    step = 1
    while step < Q.shape[-3]:  # a log-depth scan of batched products along the K axis
        Q[..., step:, :, :] = Q[..., :-step, :, :] @ Q[..., step:, :, :]
        step *= 2
    return Q


def zeroth_chains(R0s: np.ndarray, theta: np.ndarray, dt: np.ndarray, omega_n: np.ndarray, P: np.ndarray | None = None, kernel: str = "compiled", tol: float = 1e-13, max_sweeps: int = 30) -> np.ndarray:
    """The zeroth-order chains of m starts R0s (m, 3, 3) over n bins with rotation vectors θ (m, n, 3)
    and bin lengths dt (n,) → (m, n+1, 3, 3).

    ``"numpy"``: sequential in k, solved by sweeps instead: with the Earth-rate terms frozen at the last
    sweep's R_k the chain is a prefix product (vectorised); started from the navigation frame turning
    exactly, P (n+1, 3, 3) = Exp(−ω_ie^n·(t_k − t0)) at the nodes (without P, from a frame that does
    not turn), Exp(−ω t_k)·R_0·Q_k, each sweep shrinks the error by ~|ω|·t (≤ 0.05 over 10 min). Each
    chain sweeps until its own change is below ``tol``, exactly as it would alone.
    """
    _check(kernel)
    R0s, theta = np.asarray(R0s, dtype=float), np.asarray(theta, dtype=float)
    m, n = theta.shape[0], theta.shape[1]
    if kernel == "compiled":
        Rs = np.empty((m, n + 1, 3, 3))
        _chain_recursions.zeroth(np.ascontiguousarray(R0s), np.ascontiguousarray(theta), np.ascontiguousarray(dt, dtype=float), np.ascontiguousarray(omega_n, dtype=float), SMALL_ANGLE2, Rs)
        return Rs
    R0s = R0s[:, None]
    Rs = R0s @ prefix_products(so3_exp(theta), "numpy")
    if P is not None:
        Rs = P @ Rs
    active = np.arange(m)
    for _ in range(max_sweeps):
        phi = theta[active] - zeroth_order_earth_rotation(Rs[active, :n], dt, omega_n)
        new = R0s[active] @ prefix_products(so3_exp(phi), "numpy")
        done = np.max(np.abs(new - Rs[active]), axis=(1, 2, 3)) < tol
        Rs[active] = new
        active = active[~done]
        if active.size == 0:
            break
    return Rs


def linear_chains(T: np.ndarray, G: np.ndarray, D0: np.ndarray, kernel: str = "compiled") -> tuple[np.ndarray, np.ndarray]:
    """The linearised chain δ_{k+1} = T_k·δ_k + G_k·δb of m chains, T and G (m, n, 3, 3), from
    ∂δ_0/∂δ = D0 (m, 3, 3) → (∂δ_k/∂δ, ∂δ_k/∂δb), each (m, n+1, 3, 3): D_{k+1} = T_k·D_k,
    E_0 = 0, E_{k+1} = T_k·E_k + G_k.

    ``"numpy"``: Π_k = T_{k−1}···T_0 by log-depth products, D_k = Π_k·D0, E_k = Π_k·Σ_{i<k} Π_{i+1}⁻¹·G_i.
    """
    _check(kernel)
    T, G, D0 = (np.ascontiguousarray(x, dtype=float) for x in (T, G, D0))
    m, n = T.shape[0], T.shape[1]
    if kernel == "compiled":
        D, E = np.empty((m, n + 1, 3, 3)), np.empty((m, n + 1, 3, 3))
        _chain_recursions.linear(T, G, D0, D, E)
        return D, E
    Pi = np.swapaxes(prefix_products(np.swapaxes(T, -1, -2), "numpy"), -1, -2)  # Π_0..Π_n
    D = Pi @ D0[:, None]
    E = np.zeros_like(D)
    if n > 0:
        E[:, 1:] = Pi[:, 1:] @ np.cumsum(np.linalg.inv(Pi[:, 1:]) @ G, axis=1)
    return D, E
