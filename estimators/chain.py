"""The gyro chain: node attitudes on which every gyro factor of the spatial graph is zero.

Exact compensation (graph frame: the navigation frame frozen at t0) R_k = R_0·Q_k(b_g), Q_k the product
of the bias-corrected preintegrals ΔR_i·Exp(J_i·(b_g − b̂)); zeroth order (navigation frame)
R_{k+1} = R_k·Exp(θ_k − Δt_k·R_kᵀ·ω_ie^n), θ_k = Log(ΔR_k·Exp(J_k·(b_g − b̂))), the paper's eq. 14.
Shared by the smoothers' initial values (``spatial_graph``) and the rigid reduction (``rigid``).
Units: rad, rad/s, s.
"""

from __future__ import annotations

import numpy as np

from northbench.scenarios.geometry import so3_exp
from northbench.scenarios.measurement import zeroth_order_earth_rotation


def prefix_products(A: np.ndarray) -> np.ndarray:
    """Q_0 = I, Q_{k+1} = Q_k·A_k for (..., K, 3, 3) → (..., K+1, 3, 3); a log-depth scan of batched
    products along the K axis."""
    eye = np.broadcast_to(np.eye(3), A.shape[:-3] + (1, 3, 3))
    Q = np.concatenate([eye, A], axis=-3)
    step = 1
    while step < Q.shape[-3]:
        Q[..., step:, :, :] = Q[..., :-step, :, :] @ Q[..., step:, :, :]
        step *= 2
    return Q


def zeroth_chains(R0s: np.ndarray, theta: np.ndarray, P: np.ndarray, dt: np.ndarray, omega_n: np.ndarray, tol: float = 1e-13, max_sweeps: int = 30) -> np.ndarray:
    """The zeroth-order chains of m starts R0s (m, 3, 3) over n bins with rotation vectors θ (m, n, 3),
    P (n+1, 3, 3) = Exp(−ω_ie^n·(t_k − t0)) at the nodes, bin lengths dt (n,) → (m, n+1, 3, 3).

    Sequential in k, solved by sweeps instead: with the Earth-rate terms frozen at the last sweep's
    R_k the chain is a prefix product (vectorised); started from the navigation frame turning
    exactly, Exp(−ω t_k)·R_0·Q_k, each sweep shrinks the error by ~|ω|·t (≤ 0.05 over 10 min). Each
    chain sweeps until its own change is below ``tol``, exactly as it would alone.
    """
    m, n = theta.shape[0], theta.shape[1]
    R0s = np.asarray(R0s, dtype=float)[:, None]
    Rs = P @ R0s @ prefix_products(so3_exp(theta))
    active = np.arange(m)
    for _ in range(max_sweeps):
        phi = theta[active] - zeroth_order_earth_rotation(Rs[active, :n], dt, omega_n)
        new = R0s[active] @ prefix_products(so3_exp(phi))
        done = np.max(np.abs(new - Rs[active]), axis=(1, 2, 3)) < tol
        Rs[active] = new
        active = active[~done]
        if active.size == 0:
            break
    return Rs
