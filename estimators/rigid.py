"""The rigid-body reduction of the spatial graph: a start for the smoothers' Levenberg–Marquardt.

Over a record the gyro factors are far stiffer than the levelling ones (a 10-min tactical problem has
Hessian entries ~1e11 for the bin-to-bin attitudes, ~1 for heading), so a full-graph optimiser started
far from the minimum spends its steps on the stiff directions and barely moves heading. Take the
gyro integration as exact instead: every node attitude is then fixed by the initial attitude C_nb(t0)
and the gyro bias, the chain on which every gyro factor is zero — exact compensation R_k = R_0·Q_k(b_g),
Q_k the product of the bias-corrected preintegrals (graph frame: navigation frame frozen at t0);
zeroth order R_{k+1} = R_k·Exp(Log ΔR_k(b_g) − Δt_k·R_kᵀ·ω_ie^n) (navigation frame). What is left is a
9-parameter least squares — R_0, b_g, b_a — over the levelling residuals and the two bias priors,
solved here by Gauss–Newton, vectorised over the bins, with analytic Jacobians (zeroth order: the
chain by vectorised sweeps, its Jacobian by the linearised recursion). Its minimum differs from the full MAP only by
the gyro noise the nodes absorb, so the full graph started there converges in a few iterations (3 on a
tactical triad; ~10 with MEMS roll/pitch gyros, whose noise the nodes absorb much of, given QR steps).
At node 0 both graph frames are the navigation frame: R_0 is C_nb(t0).

The heading is found globally by profiling: on a grid of headings the other 8 parameters are solved
(nearly linear: tilt, biases), the lowest grid point is refined with heading free.
"""

from __future__ import annotations

import numpy as np

from northbench.scenarios.geometry import right_jacobian, right_jacobian_inv, skew, so3_exp, so3_log
from northbench.scenarios.measurement import zeroth_order_earth_rotation

from .chain import linear_chains, prefix_products
from .spatial_graph import SpatialFactors

__all__ = ["RigidProblem", "prefix_products"]


class RigidProblem:
    """The levelling residuals of ``SpatialFactors`` (either compensation) on the rigid chain from R_0, b_g.

    Cost = ½ Σ (whitened residual)², the same scale as gtsam's ``graph.error`` (levelling and bias
    priors; the gyro factors are zero by construction). Units: rad, rad/s, m/s².
    """

    def __init__(self, F: SpatialFactors, k_end: int):
        L, b = F.levelling.model, F.bins
        n = int(k_end)
        self.n = n
        self.F = F
        self.zeroth = F.compensation == "zeroth"
        self.dR, self.J = b.dR[:n], b.J[:n]
        self.b_hat = b.bias_hat
        self.dt, self.omega = b.dt[:n], F.omega
        w = 1.0 / L.sigma[:n]
        self.gP = (L.g[:n] * w)[:, None, None] * L.P[:n]  # (n, 2, 3), whitened
        self.Pf = L.z[:n] * w[:, None]
        self.PM = L.PM[:n] * w[:, None, None]
        self.PG = L.PG[:n] * w[:, None, None]
        self.u = L.u[:n]
        self.sb = F.bias_sigma
        self.sa = F.accel_bias_sigma

    def propagate(self, biases: np.ndarray):
        """Q_k (k = 0..n−1, the bin-start nodes) and the right-perturbation bias Jacobians Jc_k of Q_k,
        for m gyro biases (m, 3) → (m, n, 3, 3) each (exact compensation)."""
        w = np.einsum("kij,mj->mki", self.J, np.asarray(biases) - self.b_hat)
        Q = prefix_products(self.dR @ so3_exp(w))  # (m, n+1, 3, 3)
        # A_i(b + δb) = A_i·Exp(Jr(w_i) J_i δb), so Q_k(b + δb) = Q_k·Exp(Jc_k δb),
        # Jc_k = Q_kᵀ Σ_{i<k} Q_{i+1} Jr(w_i) J_i
        S = np.cumsum(Q[:, 1:] @ right_jacobian(w) @ self.J, axis=1)
        Jc = np.zeros(w.shape + (3,))
        Jc[:, 1:] = np.swapaxes(Q[:, 1 : self.n], -1, -2) @ S[:, :-1]
        return Q[:, : self.n], Jc

    def chain_zeroth(self, R0: np.ndarray, bias: np.ndarray) -> np.ndarray:
        """Node attitudes R_0..R_{n−1} at which every zeroth-order gyro factor is zero (``chain``)."""
        return self.chains_zeroth(np.asarray(R0, dtype=float)[None], np.asarray(bias, dtype=float)[None])[0]

    def chains_zeroth(self, R0s: np.ndarray, biases: np.ndarray) -> np.ndarray:
        """``chain_zeroth`` of m starts R0s (m, 3, 3) with gyro biases (m, 3) → (m, n, 3, 3)."""
        return self.F.chains(np.asarray(R0s, dtype=float), np.asarray(biases, dtype=float), self.n)[:, : self.n]

    def chain_zeroth_jacobians(self, Rk: np.ndarray, biases: np.ndarray):
        """Right-perturbation Jacobians of m zeroth-order chains' node attitudes Rk (m, n, 3, 3) with gyro
        biases (m, 3): ∂δ_k/∂δ (δ a rotation of R_0 in the navigation frame) and ∂δ_k/∂δb_g, each
        (m, n, 3, 3).

        The chain R_{k+1} = R_k·Exp(φ_k), φ_k = θ_k − a_k, θ_k = Log(ΔR_k·Exp(w_k)), w_k = J_k·δb,
        a_k = Δt_k·R_kᵀ·ω_ie^n, linearised: δ_{k+1} = T_k·δ_k + G_k·δb with
        T_k = Exp(φ_k)ᵀ − Jr(φ_k)·[a_k]× and G_k = Jr(φ_k)·Jr⁻¹(θ_k)·Jr(w_k)·J_k, δ_0 = R_0ᵀ·δ. So
        ∂δ_k/∂δ = Π_k·R_0ᵀ, ∂δ_k/∂δb = Π_k·Σ_{i<k} Π_{i+1}⁻¹·G_i, Π_k = T_{k−1}···T_0, run as the
        recursion itself (``chain.linear_chains``).
        """
        n = self.n
        w = np.einsum("kij,mj->mki", self.J, np.asarray(biases) - self.b_hat)
        theta = so3_log(self.dR @ so3_exp(w))
        a = zeroth_order_earth_rotation(Rk, self.dt, self.omega)
        phi = theta - a
        Jr_phi = right_jacobian(phi)
        T = np.swapaxes(so3_exp(phi), -1, -2) - Jr_phi @ skew(a)
        G = Jr_phi @ right_jacobian_inv(theta) @ right_jacobian(w) @ self.J
        return linear_chains(T[:, : n - 1], G[:, : n - 1], np.swapaxes(Rk[:, 0], -1, -2))

    def _levelling(self, Rk, biases, accel_biases):
        """Whitened residuals (m, 2n + 6) for m chains of node attitudes Rk (m, n, 3, 3), gyro biases
        (m, 3) and accelerometer biases (m, 3); with R_kᵀ (m, n, 3, 3) and p = R_kᵀ·up_k (m, n, 3)."""
        Rt = np.swapaxes(Rk, -1, -2)
        p = np.einsum("mkij,kj->mki", Rt, self.u)
        db = np.asarray(biases) - self.b_hat
        e = np.einsum("kij,mkj->mki", self.gP, p) - self.Pf + np.einsum("kij,mj->mki", self.PM, accel_biases) - np.einsum("kij,mj->mki", self.PG, db)
        r = np.concatenate([e.reshape(e.shape[0], -1), np.asarray(biases) / self.sb, np.asarray(accel_biases) / self.sa], axis=1)
        return r, Rt, p

    def residuals_many(self, R0s: np.ndarray, biases: np.ndarray, accel_biases: np.ndarray, jacobian: bool = True):
        """Whitened residuals r (m, 2n + 6) of m starts and, if asked, ∂r/∂(δ, δb_g, δb_a) (m, 2n + 6, 9),
        δ a rotation of R_0 in the navigation frame (R_0 → Exp(δ)·R_0); analytic for both compensations
        (zeroth: ``chain_zeroth_jacobians``; an approximate Jacobian would move Gauss–Newton's fixed
        point off the minimum along the flat heading direction)."""
        R0s, biases, accel_biases = (np.asarray(x, dtype=float) for x in (R0s, biases, accel_biases))
        n, m = self.n, R0s.shape[0]
        if self.zeroth:
            Rk = self.chains_zeroth(R0s, biases)
        else:
            Q, Jc = self.propagate(biases)
            Rk = R0s[:, None] @ Q
        r, Rt, p = self._levelling(Rk, biases, accel_biases)
        if not jacobian:
            return r
        gPp = self.gP @ skew(p)  # ∂/∂δ_k of a right perturbation R_k·Exp(δ_k): Exp(−δ_k)·p ≈ p + [p]×·δ_k
        if self.zeroth:
            D, Eb = self.chain_zeroth_jacobians(Rk, biases)
        else:  # δ_k = R_kᵀ·δ, and Q_k(b + δb) = Q_k·Exp(Jc_k δb)
            D, Eb = Rt, Jc
        H = np.zeros(r.shape + (9,))
        H[:, : 2 * n, 0:3] = (gPp @ D).reshape(m, -1, 3)
        H[:, : 2 * n, 3:6] = (gPp @ Eb - self.PG).reshape(m, -1, 3)
        H[:, : 2 * n, 6:9] = self.PM.reshape(-1, 3)
        H[:, 2 * n : 2 * n + 3, 3:6] = np.diag(1.0 / self.sb)
        H[:, 2 * n + 3 :, 6:9] = np.diag(1.0 / self.sa)
        return r, H

    def residuals(self, R0: np.ndarray, bias: np.ndarray, accel_bias: np.ndarray, jacobian: bool = True):
        """``residuals_many`` of one start: r (2n + 6,) and, if asked, H (2n + 6, 9)."""
        out = self.residuals_many(np.asarray(R0, dtype=float)[None], np.asarray(bias, dtype=float)[None], np.asarray(accel_bias, dtype=float)[None], jacobian)
        return (out[0][0], out[1][0]) if jacobian else out[0]

    def cost(self, R0, bias, accel_bias) -> float:
        r = self.residuals(R0, bias, accel_bias, jacobian=False)
        return 0.5 * float(r @ r)

    def solve(self, R0, bias=None, accel_bias=None, heading_free=True, iterations=20, tol=1e-10):
        """Gauss–Newton (step halved while the cost rises) from R0; heading held when not ``heading_free``.
        It stops when a step lowers the cost by no more than ``tol`` of it, or promises no more on the
        linear model. Returns (R0, b_g, b_a, cost)."""
        b = np.zeros(3) if bias is None else bias
        a = np.zeros(3) if accel_bias is None else accel_bias
        R0s, bs, as_, cs = self.solve_many(np.asarray(R0, dtype=float)[None], np.asarray(b, dtype=float)[None], np.asarray(a, dtype=float)[None], heading_free, iterations, tol)
        return R0s[0], bs[0], as_[0], float(cs[0])

    def solve_many(self, R0s, biases, accel_biases, heading_free=True, iterations=20, tol=1e-10):
        """``solve`` from m starts at once (R0s (m, 3, 3), biases and accelerometer biases (m, 3)): each
        start takes its own steps, halvings and stop, exactly as it would alone. Returns (R0s, b_g, b_a,
        costs (m,))."""
        R0s, b, a = (np.array(x, dtype=float) for x in (R0s, biases, accel_biases))
        cols = np.arange(9) if heading_free else np.array([0, 1, 3, 4, 5, 6, 7, 8])
        r, H = self.residuals_many(R0s, b, a)
        c = 0.5 * np.einsum("mi,mi->m", r, r)
        alive = np.arange(R0s.shape[0])
        for _ in range(iterations):
            if alive.size == 0:
                break
            step, gain = _gauss_newton_steps(H[alive][:, :, cols], r[alive])
            # a start whose Gauss–Newton step promises no more than ``tol`` of its cost is at its minimum:
            # it stops without trying the step (whose cost would differ from its own by rounding alone)
            flat = gain <= tol * np.maximum(c[alive], 1.0)
            alive, step = alive[~flat], step[~flat]
            if alive.size == 0:
                break
            dx = np.zeros((alive.size, 9))
            dx[:, cols] = step
            pending, stopped = np.arange(alive.size), np.zeros(alive.size, dtype=bool)
            for _halving in range(30):
                i = alive[pending]
                R1 = so3_exp(dx[pending, 0:3]) @ R0s[i]
                b1, a1 = b[i] + dx[pending, 3:6], a[i] + dx[pending, 6:9]
                r1, H1 = self.residuals_many(R1, b1, a1)
                c1 = 0.5 * np.einsum("mi,mi->m", r1, r1)
                ok = c1 <= c[i]
                j = i[ok]
                stopped[pending[ok]] = c[j] - c1[ok] <= tol * np.maximum(c[j], 1.0)
                R0s[j], b[j], a[j], r[j], H[j], c[j] = R1[ok], b1[ok], a1[ok], r1[ok], H1[ok], c1[ok]
                pending = pending[~ok]
                if pending.size == 0:
                    break
                dx[pending] *= 0.5
            stopped[pending] = True  # no halving lowered the cost: this start stops where it is
            alive = alive[~stopped]
        return R0s, b, a, c

    def search(self, level0: np.ndarray, n: int = 36):
        """Global minimum over heading: the profile on a grid of ``n`` headings (tilt and biases solved
        at each), then the best point refined with heading free. ``level0`` is C_nb at t0 with the
        levelled roll and pitch and heading 0. Returns (R0, b_g, b_a, cost, grid, profile costs)."""
        grid = np.linspace(-np.pi, np.pi, n, endpoint=False)
        Rz = so3_exp(np.stack([np.zeros(n), np.zeros(n), grid], axis=1))
        zero = np.zeros((n, 3))
        R0s, bs, as_, costs = self.solve_many(Rz @ level0, zero, zero, heading_free=False, iterations=5)
        i = int(np.argmin(costs))  # the first of equal minima
        return (*self.solve(R0s[i], bs[i], as_[i]), grid, costs)


def _gauss_newton_steps(H: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares steps x minimising |H·x + r| for stacked problems H (m, N, p), r (m, N), and the
    decrease of ½|r|² each step promises on the linear model, ½(|r|² − |H·x + r|²) (m,). By QR on
    column-scaled H: R of [H | r] = [[U, Qᵀr], [0, ·]] (Q never formed), so U·x = −(Qᵀr)[:p] and the
    promised decrease is ½|(Qᵀr)[:p]|²; the minimum-norm SVD least squares where a scaled H is
    rank-deficient or has fewer rows than columns (one coarse bin: 2 levelling rows and 6 prior rows
    for 9 unknowns)."""
    m, N, p = H.shape
    scale = np.linalg.norm(H, axis=1)
    scale[scale == 0] = 1.0
    Hs = H / scale[:, None, :]
    x = np.empty((m, p))
    gain = np.empty(m)
    full = np.zeros(m, dtype=bool)
    if N >= p:
        UR = np.linalg.qr(np.concatenate([Hs, r[:, :, None]], axis=2), mode="r")
        U, z = UR[:, :p, :p], UR[:, :p, p]
        d = np.abs(np.diagonal(U, axis1=1, axis2=2))
        full = np.all(d > 1e-12 * np.maximum(d.max(axis=1, keepdims=True), 1e-300), axis=1)
        if np.any(full):
            x[full] = np.linalg.solve(U[full], -z[full][:, :, None])[:, :, 0]
            gain[full] = 0.5 * np.einsum("mp,mp->m", z[full], z[full])
    for i in np.flatnonzero(~full):
        x[i] = np.linalg.lstsq(Hs[i], -r[i], rcond=None)[0]
        gain[i] = 0.5 * (r[i] @ r[i] - np.sum((Hs[i] @ x[i] + r[i]) ** 2))
    return x / scale, gain
