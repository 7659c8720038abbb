"""The planar model's rigid reduction, minimised globally over the initial heading in closed form.

Take the yaw gyro's integral as exact and the yaw-gyro bias at its prior mean (0): the heading at node k
is ψ_0 + θ_k, θ_k = Σ_{j<k} (Δψ_j + Ω_v·Δt_j). The horizontal gyro's prediction is then linear in
(u, v) = (cos ψ_0, sin ψ_0): pred_k = u·a_k + v·c_k + b_x·Δt_k, with a_k, c_k the prediction at θ_k and
at θ_k + π/2 (``scenarios.measurement.planar_earth_rate``, either compensation). For each ψ_0 the best
b_x under its prior is closed form, so the cost profile over ψ_0 takes O(K) once and O(1) per heading:
it is evaluated on a grid and refined by a bounded scalar minimisation on the best cell. Its minimum
starts the full problem (``planar.PlanarProblem.solve``) near the global minimum, with no multi-start
round the circle.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import minimize_scalar

from northbench.scenarios.measurement import planar_earth_rate

GRID = 720  # headings of the profile grid (0.5°)


def rigid_profile(pp, K: int, headings: np.ndarray):
    """(cost ½‖r‖² of the horizontal residuals and the b_x prior, best b_x) at each initial heading (rad),
    on the first K bins of planar problem ``pp``, the yaw chain taken as exact with b_z = 0."""
    a_, c_, d, z, w, sb = _terms(pp, K)
    u, v = np.cos(headings), np.sin(headings)
    S = _sums(a_, c_, d, z, w, sb)
    return _cost(S, u, v)


def _terms(pp, K):
    b = pp.bins
    dt = b.dt[:K]
    theta = np.concatenate([[0.0], np.cumsum(b.dpsi[: K - 1] + pp.Om_v * dt[: K - 1])])
    a_ = planar_earth_rate(theta, b.C[:K], b.S[:K], dt, pp.Om_h, pp.compensation)[0]
    c_ = planar_earth_rate(theta + 0.5 * np.pi, b.C[:K], b.S[:K], dt, pp.Om_h, pp.compensation)[0]
    w = 1.0 / (pp.Nx * pp.Nx * dt)
    return a_, c_, dt, b.Z[:K], w, pp.sbx


def _sums(a_, c_, d, z, w, sb):
    def s(x, y):
        return float(np.sum(w * x * y))

    return {
        "aa": s(a_, a_), "cc": s(c_, c_), "ac": s(a_, c_), "ad": s(a_, d), "cd": s(c_, d), "dd": s(d, d) + 1.0 / sb**2,
        "za": s(z, a_), "zc": s(z, c_), "zd": s(z, d), "zz": s(z, z),
    }  # fmt: skip


def _cost(S, u, v):
    num = S["zd"] - u * S["ad"] - v * S["cd"]
    bx = num / S["dd"]
    quad = S["zz"] - 2.0 * (u * S["za"] + v * S["zc"]) + u * u * S["aa"] + v * v * S["cc"] + 2.0 * u * v * S["ac"]
    return 0.5 * (quad - num * num / S["dd"]), bx


def rigid_start(pp, K: int, grid: int = GRID) -> np.ndarray:
    """The full problem's state x = [ψ_0 .. ψ_K, b_x, b_z] at the rigid reduction's global minimum."""
    S = _sums(*_terms(pp, K))
    h = np.linspace(-np.pi, np.pi, grid, endpoint=False)
    cost, _ = _cost(S, np.cos(h), np.sin(h))
    i = int(np.argmin(cost))
    step = 2.0 * np.pi / grid
    r = minimize_scalar(lambda p: float(_cost(S, np.cos(p), np.sin(p))[0]), bounds=(h[i] - step, h[i] + step), method="bounded", options={"xatol": 1e-10})
    psi0 = float(r.x) if r.fun <= cost[i] else float(h[i])
    bx = float(_cost(S, np.cos(psi0), np.sin(psi0))[1])
    return pp.initial(psi0, K, bx, 0.0)
