"""The rigid-body reduction of the spatial graph: a start for the smoothers' Levenberg–Marquardt.

Over a record the gyro factors are far stiffer than the levelling ones (a 10-min tactical problem has
Hessian entries ~1e11 for the bin-to-bin attitudes, ~1 for heading), so a full-graph optimiser started
far from the minimum spends its steps on the stiff directions and barely moves heading. Take the
gyro integration as exact instead: every node attitude is then fixed by the initial attitude C_nb(t0)
and the gyro bias, the chain on which every gyro factor is zero — exact compensation R_k = R_0·Q_k(b_g),
Q_k the product of the bias-corrected preintegrals (graph frame: navigation frame frozen at t0);
zeroth order R_{k+1} = R_k·Exp(Log ΔR_k(b_g) − Δt_k·R_kᵀ·ω_ie^n) (navigation frame). What is left is a
9-parameter least squares — R_0, b_g, b_a — over the levelling residuals and the two bias priors,
solved here by Gauss–Newton, vectorised over the bins (exact: analytic Jacobians; zeroth: the chain
by vectorised sweeps, forward-difference Jacobians). Its minimum differs from the full MAP only by
the gyro noise the nodes absorb, so the full graph started there converges in a few iterations (3 on a
tactical triad; ~10 with MEMS roll/pitch gyros, whose noise the nodes absorb much of, given QR steps).
At node 0 both graph frames are the navigation frame: R_0 is C_nb(t0).

The heading is found globally by profiling: on a grid of headings the other 8 parameters are solved
(nearly linear: tilt, biases), the lowest grid point is refined with heading free.
"""

from __future__ import annotations

import numpy as np
from northbench.scenarios.geometry import right_jacobian, skew, so3_exp, so3_log
from northbench.scenarios.measurement import earth_turn, zeroth_order_earth_rotation

from .spatial_graph import SpatialFactors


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


class RigidProblem:
    """The levelling residuals of ``SpatialFactors`` (either compensation) on the rigid chain from R_0, b_g.

    Cost = ½ Σ (whitened residual)², the same scale as gtsam's ``graph.error`` (levelling and bias
    priors; the gyro factors are zero by construction). Units: rad, rad/s, m/s².
    """

    def __init__(self, F: SpatialFactors, k_end: int):
        L, b = F.levelling.model, F.bins
        n = int(k_end)
        self.n = n
        self.zeroth = F.compensation == "zeroth"
        self.dR, self.J = b.dR[:n], b.J[:n]
        self.b_hat = b.bias_hat
        self.dt, self.omega = b.dt[:n], F.omega
        self.P = np.swapaxes(earth_turn(F.omega, b.node_time[:n] - b.node_time[0]), 1, 2)  # navigation frame's turn since t0
        self.h_bias = 1e-7 / max(float(b.node_time[n] - b.node_time[0]), 1e-3)  # finite-difference steps
        w = 1.0 / L.sigma[:n]
        self.gP = (L.g[:n] * w)[:, None, None] * L.P[:n]  # (n, 2, 3), whitened
        self.Pf = L.z[:n] * w[:, None]
        self.PM = L.PM[:n] * w[:, None, None]
        self.PG = L.PG[:n] * w[:, None, None]
        self.u = L.u[:n]
        self.sb = F.bias_sigma
        self.sa = F.accel_bias_sigma

    def propagate(self, bias: np.ndarray):
        """Q_k (k = 0..n−1, the bin-start nodes) and the right-perturbation bias Jacobians Jc_k of Q_k."""
        w = self.J @ (np.asarray(bias) - self.b_hat)
        A = self.dR @ so3_exp(w)
        Q = prefix_products(A)  # (n+1, 3, 3)
        # A_i(b + δb) = A_i·Exp(Jr(w_i) J_i δb), so Q_k(b + δb) = Q_k·Exp(Jc_k δb),
        # Jc_k = Q_kᵀ Σ_{i<k} Q_{i+1} Jr(w_i) J_i
        S = np.cumsum(Q[1:] @ right_jacobian(w) @ self.J, axis=0)
        Jc = np.zeros_like(self.J)
        Jc[1:] = np.swapaxes(Q[1 : self.n], 1, 2) @ S[:-1]
        return Q[: self.n], Jc

    def chain_zeroth(self, R0: np.ndarray, bias: np.ndarray, tol: float = 1e-13, max_sweeps: int = 30) -> np.ndarray:
        """Node attitudes R_0..R_{n−1} at which every zeroth-order gyro factor is zero:
        R_{k+1} = R_k·Exp(φ_k), φ_k = Log(ΔR_k·Exp(J_k δb)) − Δt_k·R_kᵀ·ω_ie^n.

        Sequential in k, solved by sweeps instead: with the Earth-rate terms frozen at the last sweep's
        R_k the chain is a prefix product (vectorised); started from the navigation frame turning
        exactly, Exp(−ω t_k)·R_0·Q_k, each sweep shrinks the error by ~|ω|·t (≤ 0.05 over 10 min).
        """
        return self.chains_zeroth(np.asarray(R0, dtype=float)[None], np.asarray(bias, dtype=float)[None], tol, max_sweeps)[0]

    def chains_zeroth(self, R0s: np.ndarray, biases: np.ndarray, tol: float = 1e-13, max_sweeps: int = 30) -> np.ndarray:
        """``chain_zeroth`` for m starts at once: R0s (m, 3, 3), biases (m, 3) → (m, n, 3, 3). Each chain
        sweeps until its own change is below ``tol``, exactly as it would alone."""
        m, n = R0s.shape[0], self.n
        theta = np.stack([so3_log(self.dR @ so3_exp(self.J @ (b - self.b_hat))) for b in biases])  # (m, n, 3)
        R0s = np.asarray(R0s, dtype=float)[:, None]
        Rs = self.P @ R0s @ prefix_products(so3_exp(theta.reshape(-1, 3)).reshape(m, n, 3, 3))[:, :n]
        active = np.arange(m)
        for _ in range(max_sweeps):
            phi = theta[active] - zeroth_order_earth_rotation(Rs[active], self.dt, self.omega)
            new = R0s[active] @ prefix_products(so3_exp(phi.reshape(-1, 3)).reshape(-1, n, 3, 3))[:, :n]
            done = np.max(np.abs(new - Rs[active]), axis=(1, 2, 3)) < tol
            Rs[active] = new
            active = active[~done]
            if active.size == 0:
                break
        return Rs

    def _levelling(self, Rk, bias, accel_bias):
        """Whitened residuals (2n + 6,) for node attitudes Rk (n, 3, 3) and R_kᵀ·up_k (n, 3, 1)."""
        Rt = np.swapaxes(Rk, 1, 2)
        p = Rt @ self.u[:, :, None]
        db = np.asarray(bias) - self.b_hat
        e = (self.gP @ p)[:, :, 0] - self.Pf + self.PM @ accel_bias - self.PG @ db
        r = np.concatenate([e.reshape(-1), np.asarray(bias) / self.sb, np.asarray(accel_bias) / self.sa])
        return r, Rt, p

    def residuals(self, R0: np.ndarray, bias: np.ndarray, accel_bias: np.ndarray, jacobian: bool = True):
        """Whitened residuals r (2n + 6,) and, if asked, ∂r/∂(δ, δb_g, δb_a) (2n + 6, 9), δ a rotation
        of R_0 in the navigation frame (R_0 → Exp(δ)·R_0). Exact compensation: analytic; zeroth: the
        δ and δb_g columns by forward differences through the chain (an approximate Jacobian would
        move Gauss–Newton's fixed point off the minimum along the flat heading direction)."""
        bias = np.asarray(bias, dtype=float)
        if self.zeroth:
            if not jacobian:
                return self._levelling(self.chain_zeroth(R0, bias), bias, accel_bias)[0]
            # forward differences (the chain's Earth-rate terms depend on R_k): the base chain and the
            # six perturbed ones swept together
            R0s, biases = [R0], [bias]
            for i in range(3):
                d = np.zeros(3)
                d[i] = 1e-7
                R0s.append(so3_exp(d[None])[0] @ R0)
                biases.append(bias)
            for i in range(3):
                b1 = bias.copy()
                b1[i] += self.h_bias
                R0s.append(R0)
                biases.append(b1)
            chains = self.chains_zeroth(np.array(R0s), np.array(biases))
            r = self._levelling(chains[0], bias, accel_bias)[0]
            H = np.zeros((r.size, 9))
            for i in range(3):
                H[:, i] = (self._levelling(chains[1 + i], bias, accel_bias)[0] - r) / 1e-7
                H[:, 3 + i] = (self._levelling(chains[4 + i], biases[4 + i], accel_bias)[0] - r) / self.h_bias
        else:
            Q, Jc = self.propagate(bias)
            r, Rt, p = self._levelling(R0 @ Q, bias, accel_bias)
            if not jacobian:
                return r
            H = np.zeros((r.size, 9))
            Hd = self.gP @ Rt @ skew(self.u)  # ∂/∂δ: R_kᵀ·Exp(−δ)·u ≈ p + R_kᵀ[u]×δ
            Hb = self.gP @ skew(p[:, :, 0]) @ Jc - self.PG  # ∂/∂δb: Exp(−Jc δb)·p ≈ p + [p]× Jc δb
            H[: 2 * self.n, 0:3] = Hd.reshape(-1, 3)
            H[: 2 * self.n, 3:6] = Hb.reshape(-1, 3)
        H[: 2 * self.n, 6:9] = self.PM.reshape(-1, 3)
        H[2 * self.n : 2 * self.n + 3, 3:6] = np.diag(1.0 / self.sb)
        H[2 * self.n + 3 :, 6:9] = np.diag(1.0 / self.sa)
        return r, H

    def cost(self, R0, bias, accel_bias) -> float:
        r = self.residuals(R0, bias, accel_bias, jacobian=False)
        return 0.5 * float(r @ r)

    def solve(self, R0, bias=None, accel_bias=None, heading_free=True, iterations=20, tol=1e-10):
        """Gauss–Newton (step halved while the cost rises) from R0; heading held when not ``heading_free``.
        Returns (R0, b_g, b_a, cost)."""
        b = np.zeros(3) if bias is None else np.asarray(bias, dtype=float).copy()
        a = np.zeros(3) if accel_bias is None else np.asarray(accel_bias, dtype=float).copy()
        R0 = np.asarray(R0, dtype=float)
        cols = np.arange(9) if heading_free else np.array([0, 1, 3, 4, 5, 6, 7, 8])
        r, H = self.residuals(R0, b, a)
        c = 0.5 * float(r @ r)
        for _ in range(iterations):
            Hs = H[:, cols]
            scale = np.linalg.norm(Hs, axis=0)
            scale[scale == 0] = 1.0
            x, *_ = np.linalg.lstsq(Hs / scale, -r, rcond=None)
            x /= scale
            dx = np.zeros(9)
            dx[cols] = x
            for _halving in range(30):
                R1 = so3_exp(dx[None, 0:3])[0] @ R0
                r1, H1 = self.residuals(R1, b + dx[3:6], a + dx[6:9])
                c1 = 0.5 * float(r1 @ r1)
                if c1 <= c:
                    break
                dx *= 0.5
            else:
                break
            R0, b, a, r, H = R1, b + dx[3:6], a + dx[6:9], r1, H1
            done = c - c1 <= tol * max(c, 1.0)
            c = c1
            if done:
                break
        return R0, b, a, c

    def search(self, level0: np.ndarray, n: int = 36):
        """Global minimum over heading: the profile on a grid of ``n`` headings (tilt and biases solved
        at each), then the best point refined with heading free. ``level0`` is C_nb at t0 with the
        levelled roll and pitch and heading 0. Returns (R0, b_g, b_a, cost, grid, profile costs)."""
        grid = np.linspace(-np.pi, np.pi, n, endpoint=False)
        best, costs = None, np.empty(n)
        for i, psi in enumerate(grid):
            Rz = so3_exp(np.array([[0.0, 0.0, psi]]))[0]
            sol = self.solve(Rz @ level0, heading_free=False, iterations=5)
            costs[i] = sol[3]
            if best is None or sol[3] < best[3]:
                best = sol
        return (*self.solve(best[0], best[1], best[2]), grid, costs)
