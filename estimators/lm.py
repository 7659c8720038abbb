"""``lm``: batch MAP over the whole pose graph by Levenberg–Marquardt.

Spatial model: gtsam's Levenberg–Marquardt algorithm (``levenberg.optimize``: gtsam's linearisation,
damping and elimination, the loop in Python so that the Python factors see the caller's Values) on the
factors of ``spatial_graph`` — the very factors ``isam2`` uses, so that batch against incremental is the
only difference. gtsam rather than scipy because the gyro factors are gtsam's own C++ AHRSFactor on the
SO(3) manifold. Every solve starts at a rigid minimum, where Gauss–Newton steps are already good, so
its steps are Gauss–Newton's (undamped) until one fails the model-fidelity test; damping then starts at
``FIRST_LAMBDA`` (rather than gtsam's 1e-5). A fixed first λ would damp the heading most of all:
Marquardt's λ·diag(H) weighs on a direction against its curvature relative to diag(H), and for the
heading, a rotation common to every node, that ratio is the smallest and falls with the number of
bins, far below 1e-10 on the paper's fine bins (``benchmarks/damping_curvature.py``), so with damping
from the first step each solve crept to its minimum.

Planar model (the paper's own method, §V): Levenberg–Marquardt with sparse direct steps
(``planar.PlanarProblem``) on heading at every node plus the two gyro biases, with the zeroth-order
prediction of eq. 14 or the exact one (docs/design.md, "Earth-rate compensation").

Rotations make the cost non-convex and, at low noise, badly scaled (gyro-factor Hessian entries ~1e11
against ~1 for heading), so no full-graph optimiser is started far from the minimum. The heading is
found globally on the rigid reduction (``rigid.RigidProblem``: gyro integration taken as exact, only
C_nb(t0) and the biases free), profiled over ``heading_grid`` headings on a coarse exact graph (bins of
``coarse_bin_s``), refined on the full-resolution graph, and the full graph is solved from there with
Marquardt-scaled damping. A batch estimator solves on the data up to each evaluation time; each solve
after the first is also started from the rigid minimum nearest the last solve, and once the heading
1σ is below ``settle_sigma_deg`` that warm start alone is used. The planar model starts at its rigid
reduction's closed-form global minimum (``planar_rigid``); ``starts`` adds that many cold starts round the
circle (planar only).
"""

from __future__ import annotations

import numpy as np

from northbench.scenarios.geometry import node_at

from . import params as P
from .base import Estimate, EstimateBuilder, Estimator, Problem, heading_with_sigma
from .heading_search import CoarseSearch, global_start, honest_sigma, lm_params, spatial_noise
from .levenberg import optimize
from .marginals import marginal_covariances
from .planar import PlanarProblem
from .preintegration import preintegrate
from .rigid import RigidProblem
from .spatial_graph import A, B, R, SpatialFactors


FIRST_LAMBDA = 1e-10  # the damping λ once a Gauss–Newton step of a spatial solve has failed
# a rigid start stops once a step lowers its cost by no more than this fraction: the full-graph solve
# from it ends at the same minimum (to its own tolerance) as from a start refined to 1e-10
START_TOL = 1e-6


class LevenbergMarquardt(Estimator):
    name = "lm"
    version = "1.6"
    models = ("spatial", "planar")
    family = "smoother"
    param_constraints = {
        "model": P.MODEL,
        "compensation": P.COMPENSATION,
        "bin_s": P.BIN_S,
        "starts": P.Interval(0, 64, integer=True),
        "heading_grid": P.HEADING_GRID,
        "coarse_bin_s": P.COARSE_BIN_S,
        "max_iterations": P.MAX_ITERATIONS,
        "settle_sigma_deg": P.Interval(0.0, 180.0, open_lo=True, unit="deg"),
    }
    summary = "batch MAP smoother: Levenberg-Marquardt over the preintegral pose graph (gtsam; scipy for planar), global heading search"

    def __init__(self, *, model="auto", compensation="exact", bin_s=1.0, starts=0, heading_grid=36, coarse_bin_s=10.0, max_iterations=100, settle_sigma_deg=2.0):
        self.model = model
        self.compensation = compensation
        self.bin_s = bin_s
        self.starts = starts
        self.heading_grid = heading_grid
        self.coarse_bin_s = coarse_bin_s
        self.max_iterations = max_iterations
        self.settle_sigma_deg = settle_sigma_deg

    def _align(self, problem: Problem) -> Estimate:
        if problem.model == "planar":
            return PlanarProblem(problem, self.compensation, self.bin_s).solve_batch(self.starts)
        rec, lat, sensor = problem.record, problem.latitude, problem.sensor
        N, vrw = spatial_noise(sensor)
        bins = preintegrate(rec, self.bin_s, gyro_noise_density=N, accel_noise_density=vrw)
        F = SpatialFactors(bins, lat, sensor, self.compensation)
        out = EstimateBuilder(problem.eval_times, {"compensation": self.compensation, "bin_s": self.bin_s})
        search = None
        prev = None  # values of the last solve
        settled = False
        for te in problem.eval_times:
            k_end = int(node_at(bins.node_time, te, first=1))
            g = F.graph(k_end)
            # rigid minima (C_nb(t0), b_g, b_a, cost): the global one while unsettled, the one nearest the
            # last solve; the full graph is solved from the lower (their costs are on the same problem)
            rp = RigidProblem(F, k_end)
            candidates = []
            if not settled:
                search = search or CoarseSearch(rec, lat, sensor, self.coarse_bin_s, self.heading_grid, preintegrated=(self.bin_s, bins))
                candidates.append(global_start(search, rp, bins.node_time[k_end], tol=START_TOL))
            if prev is not None:
                candidates.append(rp.solve(prev.atRot3(R(0)).matrix(), prev.atVector(B), prev.atVector(A), tol=START_TOL))
            C0, b, a, _ = min(candidates, key=lambda c: c[3])
            v0 = F.initial_values(C0, b, k_end, accel_bias=a)
            params = lm_params(self.max_iterations)
            params.setlambdaInitial(FIRST_LAMBDA)
            best, _, linear = optimize(g, v0, params, prepare=lambda v, k=k_end: F.arm(v, k), gauss_newton_first=True, keep_linear=True)
            F.arm(best, k_end)
            prev = best
            s0 = self._report(out, F, g, best, k_end, search, linear)
            settled = bool(np.isfinite(s0) and s0 < np.radians(self.settle_sigma_deg))
        return out.build()

    @staticmethod
    def _report(out: EstimateBuilder, F: SpatialFactors, g, values, k_end: int, search=None, linear=None) -> float:
        """Add the estimate at ``values`` to ``out``; the covariances from ``linear`` (the solve's last
        linearisation: at ``values`` or one converged step, a small fraction of 1σ, before) where given.
        Returns the initial heading's 1σ (rad)."""
        bk = F.bias_key(k_end)
        m = marginal_covariances(g, values, [R(0), R(k_end), bk], linear=linear)
        c0, ck, cb = m[R(0)], m[R(k_end)], m[bk]
        h0, s0 = heading_with_sigma(F.nav_attitude(0, values.atRot3(R(0))), c0)
        hk, sk = heading_with_sigma(F.nav_attitude(k_end, values.atRot3(R(k_end))), ck)
        if search is not None:
            s0p = honest_sigma(search, F.bins.node_time[k_end], h0, s0)
            if s0p > s0:
                sk = sk * s0p / s0 if np.isfinite(s0) and s0 > 0 else s0p
                s0 = s0p
        out.add(hk, sk, h0, s0, values.atVector(bk), np.sqrt(np.abs(np.diag(cb))))
        return s0
