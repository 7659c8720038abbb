"""The planar measurement model (the paper's §V, eq. 12–16) as a least-squares problem.

A level platform turning about the vertical, one horizontal gyro (x) and one yaw gyro (z). Unknowns:
heading ψ_k at each bin node and the biases b_x, b_z. Per bin k (docs/design.md, "The two measurement models"):

- yaw:        ψ_{k+1} − ψ_k = ∫ω_z dτ + Ω sin L·Δt − b_z·Δt        (σ = N_z √Δt)
- horizontal: Z_k = ∫ω_x dτ = Ω_h cos ψ_k·Δt + b_x·Δt               (zeroth order, eq. 14)
              Z_k = Ω_h [cos ψ_k·C_k − sin ψ_k·S_k] + b_x·Δt         (exact; C_k, S_k from the yaw gyro)
  with σ = N_x √Δt; plus the turn-on priors on b_x and b_z.

Solved by Levenberg–Marquardt, started at the global minimum of the rigid reduction over the initial
heading (``planar_rigid``). The normal equations are tridiagonal in ψ (the yaw chain), bordered by the two
bias columns: each step is one banded LAPACK solve of the tridiagonal block (scipy.linalg.solve_banded)
and the 2×2 Schur complement of the biases, O(K) (``solve_bordered``).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.linalg import LinAlgError, solve_banded
from scipy.sparse.linalg import splu

from northbench.scenarios.earth import OMEGA_IE

from northbench.scenarios.bias_model import BiasModel
from northbench.scenarios.measurement import check_compensation, planar_earth_rate

from .base import Estimate, EstimateBuilder, Problem, UnsupportedInput
from .planar_rigid import rigid_start
from .preintegration import preintegrate

FIRST_LAMBDA = 1e-6  # the damping λ once a Gauss–Newton step has failed to lower the cost
MIN_LAMBDA = 1e-12


class PlanarProblem:
    def __init__(self, problem: Problem, compensation: str, bin_s: float):
        check_compensation(compensation)
        self.problem = problem
        self.compensation = compensation
        rec, lat, s = problem.record, problem.latitude, problem.sensor
        if BiasModel.from_triad(s.gyro, axes=[0, 2]).varying:
            raise UnsupportedInput("the planar smoother holds constant gyro biases; with bias instability or rate random walk in the sensor model use model 'spatial' or a filter")
        self.Om_h = OMEGA_IE * np.cos(lat)
        self.Om_v = OMEGA_IE * np.sin(lat)
        N = np.asarray(s.gyro.noise_density, dtype=float)
        self.Nx, self.Nz = max(N[0], 1e-15), max(N[2], 1e-15)
        sb = np.maximum(np.asarray(s.gyro.bias_sigma, dtype=float), 1e-12)
        self.sbx, self.sbz = sb[0], sb[2]
        self.bins = preintegrate(rec, bin_s, gyro_noise_density=N, yaw_rate_offset=self.Om_v, planar=True, rotation=False)

    # x = [ψ_0 .. ψ_K, b_x, b_z]
    def residuals(self, x, K):
        b = self.bins
        psi, bx, bz = x[: K + 1], x[K + 1], x[K + 2]
        dt = b.dt[:K]
        ry = (psi[1:] - psi[:-1] - (b.dpsi[:K] + self.Om_v * dt - bz * dt)) / (self.Nz * np.sqrt(dt))
        pred = planar_earth_rate(psi[:-1], b.C[:K], b.S[:K], dt, self.Om_h, self.compensation)[0] + bx * dt
        rh = (b.Z[:K] - pred) / (self.Nx * np.sqrt(dt))
        return np.concatenate([ry, rh, [bx / self.sbx, bz / self.sbz]])

    def _jacobian_terms(self, x, K):
        """The Jacobian's non-zeros: (wy, wh, dpred, dt) with ∂r_yaw,k/∂(ψ_k, ψ_k+1, b_z) = (−wy, wy, wy·dt)
        and ∂r_h,k/∂(ψ_k, b_x) = (−wh·dpred, −wh·dt)."""
        b = self.bins
        psi = x[: K + 1]
        dt = b.dt[:K]
        wy = 1.0 / (self.Nz * np.sqrt(dt))
        wh = 1.0 / (self.Nx * np.sqrt(dt))
        dpred = planar_earth_rate(psi[:-1], b.C[:K], b.S[:K], dt, self.Om_h, self.compensation)[1]
        return wy, wh, dpred, dt

    def jacobian(self, x, K):
        """The sparse Jacobian of ``residuals`` (the reference the normal equations are tested against)."""
        wy, wh, dpred, dt = self._jacobian_terms(x, K)
        k = np.arange(K)
        nx = K + 3
        rows = np.concatenate([k, k, k, K + k, K + k, [2 * K, 2 * K + 1]])
        cols = np.concatenate([k + 1, k, np.full(K, K + 2), k, np.full(K, K + 1), [K + 1, K + 2]])
        vals = np.concatenate([wy, -wy, wy * dt, -wh * dpred, -wh * dt, [1.0 / self.sbx, 1.0 / self.sbz]])
        return sp.csr_matrix((vals, (rows, cols)), shape=(2 * K + 2, nx))

    def normal_equations(self, x, r, K):
        """Gauss–Newton H = JᵀJ (CSC, one fixed pattern per K) and g = Jᵀr, written from the
        Jacobian's structure: the yaw chain makes H tridiagonal in ψ, bordered by the two bias columns.
        Equal to ``jacobian``'s JᵀJ and Jᵀr to rounding, without building J. → (H, g, ψ diagonal, H[b_x, b_x], H[b_z, b_z])."""
        diag, off, hx, hz, hxx, hzz, g = self.normal_terms(x, r, K)
        indptr, indices, slots = self._pattern(K)
        data = np.empty(indices.size)
        sub, dia, sup, bx_, bz_, xcol, zcol = slots
        data[sub] = off  # H[ψ_j-1, ψ_j] in column j
        data[dia] = diag
        data[sup] = off  # H[ψ_j+1, ψ_j]
        data[bx_] = hx[:K]
        data[bz_] = hz
        data[xcol[:-1]] = hx[:K]
        data[xcol[-1]] = hxx
        data[zcol[:-1]] = hz
        data[zcol[-1]] = hzz
        H = sp.csc_matrix((data, indices, indptr), shape=(K + 3, K + 3))
        return H, g, diag, hxx, hzz

    def normal_terms(self, x, r, K):
        """The non-zeros of H = JᵀJ and g = Jᵀr: (ψ diagonal (K+1), ψ off-diagonal H[ψ_k, ψ_k+1] (K),
        H[ψ, b_x] (K+1), H[ψ, b_z] (K+1), H[b_x, b_x], H[b_z, b_z], g (K+3)); H[b_x, b_z] = 0."""
        wy, wh, dpred, dt = self._jacobian_terms(x, K)
        ry, rh = r[:K], r[K : 2 * K]
        a = wy * wy  # yaw chain weights
        hh = (wh * dpred) ** 2
        # ψ block: tridiagonal
        diag = np.zeros(K + 1)
        diag[:K] += a + hh
        diag[1:] += a
        off = -a  # H[ψ_k, ψ_k+1]
        # borders: H[ψ_j, b_x], H[ψ_j, b_z]
        hx = np.zeros(K + 1)
        hx[:K] = wh * wh * dpred * dt
        hz = np.zeros(K + 1)
        hz[:K] -= a * dt
        hz[1:] += a * dt
        hxx = float(np.sum((wh * dt) ** 2)) + 1.0 / self.sbx**2
        hzz = float(np.sum((wy * dt) ** 2)) + 1.0 / self.sbz**2
        g = np.zeros(K + 3)
        g[:K] -= wy * ry + wh * dpred * rh
        g[1 : K + 1] += wy * ry
        g[K + 1] = float(-np.sum(wh * dt * rh)) + r[2 * K] / self.sbx
        g[K + 2] = float(np.sum(wy * dt * ry)) + r[2 * K + 1] / self.sbz
        return diag, off, hx, hz, hxx, hzz, g

    def _pattern(self, K):
        """CSC pattern of H for K bins: (indptr, indices, slots of each kind of entry in the data)."""
        cache = self.__dict__.setdefault("_patterns", {})
        if K in cache:
            return cache[K]
        rows, cols = [], []
        j = np.arange(K + 1)
        kinds = {
            "sub": (j[1:] - 1, j[1:]),
            "dia": (j, j),
            "sup": (j[:-1] + 1, j[:-1]),
            "bx": (np.full(K, K + 1), j[:-1]),
            "bz": (np.full(K + 1, K + 2), j),
            "xcol": (np.concatenate([j[:-1], [K + 1]]), np.full(K + 1, K + 1)),
            "zcol": (np.concatenate([j, [K + 2]]), np.full(K + 2, K + 2)),
        }
        sizes = [v[0].size for v in kinds.values()]
        rows = np.concatenate([v[0] for v in kinds.values()])
        cols = np.concatenate([v[1] for v in kinds.values()])
        order = np.lexsort((rows, cols))  # column-major, rows ascending
        where = np.empty_like(order)
        where[order] = np.arange(order.size)
        slots = np.split(where, np.cumsum(sizes)[:-1])
        indptr = np.concatenate([[0], np.cumsum(np.bincount(cols, minlength=K + 3))])
        cache[K] = out = (indptr, rows[order].astype(np.int32), tuple(slots))
        return out

    def initial(self, psi0, K, bx=0.0, bz=0.0):
        b = self.bins
        rel = np.concatenate([[0.0], np.cumsum(b.dpsi[:K] + self.Om_v * b.dt[:K] - bz * b.dt[:K])])
        return np.concatenate([psi0 + rel, [bx, bz]])

    def solve(self, x0, K, max_iterations: int = 100):
        """Levenberg–Marquardt (Marquardt's diagonal scaling) from x0 on the first K bins. → (x, cost = ½‖r‖²).

        Not scipy's least_squares: on sparse problems its trust-region step is solved iteratively
        (LSMR), and the tight yaw chain of 0.1-s bins (6000 nodes) makes that orders of magnitude slower
        than a direct solve, for the same minimum. Each step: ``solve_bordered`` of the damped normal
        equations. The steps are Gauss–Newton's (λ = 0) until one fails to lower the cost; damping then
        starts at ``FIRST_LAMBDA``. Every start is near its minimum, and Marquardt's λ·diag(H) damps
        the heading, a rotation common to every node whose curvature is a tiny fraction of diag(H),
        most of all (``lm``'s docstring)."""
        x = np.asarray(x0, dtype=float).copy()
        r = self.residuals(x, K)
        cost = 0.5 * float(r @ r)
        lam = 0.0
        for _ in range(max_iterations):
            diag, off, hx, hz, hxx, hzz, g = self.normal_terms(x, r, K)
            D = np.maximum(np.concatenate([diag, [hxx, hzz]]), 1e-300)
            while True:
                try:
                    dx = solve_bordered(diag + lam * D[: K + 1], off, hx, hz, hxx + lam * D[K + 1], hzz + lam * D[K + 2], -g)
                except (LinAlgError, ValueError):  # singular: damp harder
                    dx = None
                if dx is not None and np.all(np.isfinite(dx)):
                    xn = x + dx
                    rn = self.residuals(xn, K)
                    cn = 0.5 * float(rn @ rn)
                    if cn <= cost:
                        break
                    if negligible(cn - cost, cost, dx):
                        return x, cost  # at the minimum: the step's change of the cost is rounding
                lam = FIRST_LAMBDA if lam == 0.0 else 10.0 * lam
                if lam > 1e12:
                    return x, cost
            if lam > 0.0:
                lam = max(lam / 10.0, MIN_LAMBDA)
            converged = negligible(cost - cn, cost, dx)
            x, r, cost = xn, rn, cn
            if converged:
                break
        return x, cost

    def covariance_terms(self, x, K):
        """(σ ψ_0, σ ψ_K, σ b_x, σ b_z) from the Gauss–Newton information JᵀJ at x."""
        H = self.normal_equations(x, self.residuals(x, K), K)[0]
        nx = K + 3
        E = np.zeros((nx, 4))
        E[0, 0] = E[K, 1] = E[K + 1, 2] = E[K + 2, 3] = 1.0
        d = np.sqrt(H.diagonal())
        Hs = sp.diags(1 / d) @ H @ sp.diags(1 / d)
        try:
            X = splu(Hs.tocsc()).solve(E / d[:, None])
            var = np.einsum("ij,ij->j", E / d[:, None], X)
        except RuntimeError:
            var = np.full(4, np.inf)
        return np.sqrt(np.where(var > 0, var, np.inf))

    def solve_batch(self, starts: int = 0) -> Estimate:
        """Solve on the data up to each evaluation time, from the rigid reduction's global minimum
        (``planar_rigid.rigid_start``), the last solution continued by the rigid minimum's node-to-node
        increments (with the last solution's biases), and ``starts`` cold starts spread round the circle;
        the lowest cost is kept."""
        b = self.bins
        out = EstimateBuilder(self.problem.eval_times, {"compensation": self.compensation, "model": "planar"})
        prev = None
        for te in self.problem.eval_times:
            K = int(max(np.searchsorted(b.node_time, te + 1e-9, side="right") - 1, 1))
            K = min(K, b.K)
            rigid = rigid_start(self, K)
            cands = [rigid] + [self.initial(p, K) for p in np.linspace(-np.pi, np.pi, starts, endpoint=False)]
            if prev is not None:
                px, pK = prev
                xw = np.concatenate([px[: pK + 1], px[pK] + (rigid[pK + 1 : K + 1] - rigid[pK]), px[pK + 1 : pK + 3]])
                cands.append(xw)
            best = min((self.solve(x0, K) for x0 in cands), key=lambda r: r[1])[0]
            prev = (best, K)
            s0, sK, sbx, sbz = self.covariance_terms(best, K)
            out.add(best[K], sK, best[0], s0, [best[K + 1], 0.0, best[K + 2]], [sbx, np.inf, sbz])
        return out.build()


def negligible(change: float, cost: float, dx: np.ndarray) -> bool:
    """True when a step ``dx`` changing the cost by ``change`` (the rise of a rejected step, the fall of
    an accepted one) is negligible: a change of no more than 1e-12 of the cost, or a step under 1e-12
    in every component. ``PlanarProblem.solve`` stops there."""
    return change <= 1e-12 * max(cost, 1e-300) or float(np.max(np.abs(dx))) < 1e-12


def solve_bordered(diag, off, hx, hz, hxx, hzz, rhs):
    """Solve H·x = rhs for the planar normal equations' shape: H's ψ block tridiagonal (``diag`` (K+1),
    ``off`` (K)), bordered by the b_x and b_z columns ``hx``, ``hz`` (K+1) with H[b_x, b_x] = ``hxx``,
    H[b_z, b_z] = ``hzz`` and H[b_x, b_z] = 0. The tridiagonal block by LAPACK's banded LU with partial
    pivoting (scipy.linalg.solve_banded), then the 2×2 Schur complement of the biases. Raises
    LinAlgError where H is singular."""
    n = diag.size
    ab = np.empty((3, n))
    ab[0, 0], ab[0, 1:] = 0.0, off  # super-diagonal
    ab[1] = diag
    ab[2, :-1], ab[2, -1] = off, 0.0  # sub-diagonal (symmetric)
    B = np.stack([hx, hz], axis=1)
    X = solve_banded((1, 1), ab, np.column_stack([rhs[:n], B]), overwrite_ab=True, overwrite_b=True, check_finite=False)
    u, V = X[:, 0], X[:, 1:]
    S = np.array([[hxx, 0.0], [0.0, hzz]]) - B.T @ V  # the biases' Schur complement
    y = np.linalg.solve(S, rhs[n:] - B.T @ u)
    return np.concatenate([u - V @ y, y])
