"""The smoothers' global heading search (shared by ``lm`` and ``isam2``).

Rotations make the cost non-convex and, at low noise, badly scaled (gyro-factor Hessian entries ~1e11
against ~1 for heading), so no full-graph optimiser is started far from the minimum. The heading is
found globally on the rigid reduction (``rigid.RigidProblem``: gyro integration taken as exact, only
C_nb(t0) and the biases free), profiled over a grid of headings on a coarse exact graph
(``CoarseSearch``) and refined on the estimator's own bins (``global_start``). Where heading is weakly
observable the Laplace σ is replaced by the profile posterior's (``honest_sigma``).
"""

from __future__ import annotations

from typing import NamedTuple

import gtsam
import numpy as np

from northbench.scenarios.earth import heading_from_matrix, heading_jacobian_body
from northbench.scenarios.geometry import UNIFORM_HEADING_SIGMA, UNOBSERVABLE_ABOVE_DEG, node_at, wrap_angle

from .preintegration import preintegrate
from .rigid import RigidProblem
from .spatial_graph import R, SpatialFactors


def lm_params(max_iterations: int) -> gtsam.LevenbergMarquardtParams:
    p = gtsam.LevenbergMarquardtParams()
    p.setMaxIterations(int(max_iterations))
    p.setRelativeErrorTol(1e-9)
    p.setAbsoluteErrorTol(1e-9)
    # Marquardt scaling: damping λ·diag(H). With gtsam's default λ·I (λ ≤ 1e5) against Hessian entries
    # up to ~1e11 (the gyro factors of a tactical grade), a step that raises the cost cannot be shortened
    # and the optimiser stops where it started.
    p.setDiagonalDamping(True)
    # QR, not Cholesky: the information spans ~1e-1 (heading) to ~1e13 (a navigation-grade gyro's bins);
    # the normal equations square that condition number and the steps lose their accuracy — 100
    # iterations short of the minimum on a nav-grade heading gyro, where QR takes ~10
    p.setLinearSolverType("MULTIFRONTAL_QR")
    return p


def spatial_noise(sensor):
    return np.asarray(sensor.gyro.noise_density, dtype=float), np.asarray(sensor.accel.noise_density, dtype=float)


def heading_factor(key: int, psi: float, sigma: float):
    """Pins the heading of a Rot3 (C_nb) at psi (rad) with 1σ ``sigma`` (used only to profile)."""

    def error(this, values, H):
        C = values.atRot3(key).matrix()
        if H is not None:
            H[0] = heading_jacobian_body(C).reshape(1, 3)
        return np.array([float(wrap_angle(heading_from_matrix(C) - psi))])

    return gtsam.CustomFactor(gtsam.noiseModel.Isotropic.Sigma(1, sigma), [key], error)


PROFILE_ABOVE_DEG = 20.0  # a linearised heading 1σ above this is replaced by the profile posterior's


def honest_sigma(search: CoarseSearch, t_end: float, psi0: float, s0: float) -> float:
    """The larger of the Laplace σ and the profile-posterior σ when the heading is weakly observable;
    the σ of a uniform heading (π/√3) once either exceeds 60°: the data do not tell heading."""
    if np.isfinite(s0) and s0 <= np.radians(PROFILE_ABOVE_DEG):
        return s0
    s = max(s0 if np.isfinite(s0) else UNIFORM_HEADING_SIGMA, search.profile_sigma(t_end, psi0))
    return UNIFORM_HEADING_SIGMA if s > np.radians(UNOBSERVABLE_ABOVE_DEG) else s


class Start(NamedTuple):
    """A global start for a full-graph solve: C_nb at t0, gyro bias (rad/s), accelerometer bias (m/s²)
    and the cost (½Σr², as gtsam's ``graph.error``) at which the coarse search found them."""

    C0: np.ndarray
    bias: np.ndarray
    accel_bias: np.ndarray
    cost: float


class CoarseSearch:
    """Global heading search on a coarse exact graph (bins of ``coarse_bin_s``), by its rigid reduction.

    The coarse bins are preintegrated once. ``best(t_end)`` profiles the data up to t_end over a grid of
    ``grid`` headings with ``rigid.RigidProblem`` (gyro integration taken as exact: only C_nb(t0) and the
    biases are free) and returns the global minimum as a ``Start``. A full-graph optimiser started
    anywhere else may stop in a false minimum or, at low noise, not move at all (the gyro factors'
    Hessian is ~1e11 against ~1 for heading).
    """

    def __init__(self, record, latitude, sensor, coarse_bin_s=10.0, grid=36, preintegrated=None):
        N, vrw = spatial_noise(sensor)
        # bins short enough that the bias prior turns them by ≤ 0.01 rad: the bias correction of a
        # preintegral is first order, and a consumer gyro's bias (~1°/s) would ruin a 10-s bin
        sb = float(np.max(sensor.gyro.bias_sigma))
        cb = min(coarse_bin_s, max(record.duration / 4.0, 0.01), max(0.01 / sb, 1.0) if sb > 0 else np.inf)
        # preintegrated: (bin_s, bins) of this record already preintegrated with spatial_noise(sensor),
        # used as they are when bin_s is the coarse bin length
        if preintegrated is not None and preintegrated[0] == cb:
            self.bins = preintegrated[1]
        else:
            self.bins = preintegrate(record, cb, gyro_noise_density=N, accel_noise_density=vrw)
        self.F = SpatialFactors(self.bins, latitude, sensor, "exact")
        self.grid = int(grid)
        self._found: dict[int, tuple] = {}

    def _rigid(self, t_end: float):
        """(k_end, RigidProblem, rigid search result) for the data up to t_end, cached per node."""
        k_end = int(node_at(self.bins.node_time, t_end, first=1))
        if k_end not in self._found:
            rp = RigidProblem(self.F, k_end)
            self._found[k_end] = (rp, rp.search(self.F.level_attitude(0.0), self.grid))
        return (k_end, *self._found[k_end])

    def best(self, t_end: float) -> Start:
        _, _, (R0, b, a, cost, _, _) = self._rigid(t_end)
        return Start(R0, b, a, cost)

    def profile_sigma(self, t_end: float, psi_map: float, n: int = 12) -> float:
        """RMS deviation of the initial heading from ``psi_map`` under the profile posterior.

        For a weakly observable heading the Gaussian (Laplace) σ is far too small: the posterior is
        not Gaussian on the circle. Here heading is pinned on a grid of ``n`` values by a tight factor,
        everything else optimised on the coarse graph — started from the rigid solution at that heading,
        so that each pinned solve is at its own minimum — and p(ψ) ∝ exp(−cost(ψ)).
        """
        F = self.F
        k_end, rp, _ = self._rigid(t_end)
        g = F.graph(k_end)
        grid = psi_map + np.linspace(-np.pi, np.pi, n, endpoint=False)
        costs = []
        for psi in grid:
            R0, b, a, _ = rp.solve(F.level_attitude(psi), heading_free=False, iterations=10)
            gp = gtsam.NonlinearFactorGraph(g)
            gp.add(heading_factor(R(0), heading_from_matrix(R0), 1e-3))
            v0 = F.initial_values(R0, b, k_end, accel_bias=a)
            res = gtsam.LevenbergMarquardtOptimizer(gp, v0, lm_params(20)).optimize()
            costs.append(g.error(res))
        c = np.asarray(costs)
        p = np.exp(-(c - c.min()))
        p /= p.sum()
        d = wrap_angle(grid - psi_map)
        return float(np.sqrt(np.sum(p * d**2)))


def global_start(search: CoarseSearch, rp: RigidProblem, t_end: float, tol: float = 1e-10):
    """The coarse search's global minimum on the data up to t_end, refined to the rigid minimum of
    ``rp`` (the estimator's own bins and compensation) to ``tol`` (``RigidProblem.solve``'s stopping
    fraction of the cost): (C_nb at t0, b_g, b_a, cost)."""
    st = search.best(t_end)
    return rp.solve(st.C0, st.bias, st.accel_bias, tol=tol)
