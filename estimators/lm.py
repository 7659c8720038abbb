"""``lm``: batch MAP over the whole pose graph by Levenberg–Marquardt.

Spatial model: gtsam's LevenbergMarquardtOptimizer on the factors of ``spatial_graph`` — the very
factors ``isam2`` uses, so that batch against incremental is the only difference. gtsam rather than
scipy because the factors are gtsam's own C++ AHRSFactor / AttitudeFactor on the SO(3) manifold.

Planar model (the paper's own method, §V): scipy.optimize.least_squares on heading at every node
plus the two gyro biases, with the zeroth-order prediction of eq. 14 or the exact one (DESIGN.md).

Rotations make the cost non-convex, so the heading is found globally: a multi-start from ``starts``
headings evenly spread on the circle is solved on a coarse graph (bins of ``coarse_bin_s``, exact
compensation), and the best start seeds the full-resolution solve. A batch estimator solves on the
data up to each evaluation time; each solve after the first is also warm-started from the last one.
"""

from __future__ import annotations

import gtsam
import numpy as np

from scenarios.earth import OMEGA_IE, heading_from_matrix

from .base import Estimate, EstimateBuilder, Estimator, Problem, heading_with_sigma
from .marginals import marginal_covariances
from .planar import PlanarProblem
from .preintegration import preintegrate
from .spatial_graph import A, B, R, SpatialFactors


def lm_params(max_iterations: int) -> gtsam.LevenbergMarquardtParams:
    p = gtsam.LevenbergMarquardtParams()
    p.setMaxIterations(int(max_iterations))
    p.setRelativeErrorTol(1e-9)
    p.setAbsoluteErrorTol(1e-9)
    return p


def node_at(node_time: np.ndarray, t: float) -> int:
    """Index of the last node at or before t."""
    return int(np.clip(np.searchsorted(node_time, t + 1e-9, side="right") - 1, 0, node_time.size - 1))


def spatial_noise(sensor):
    return np.asarray(sensor.gyro.noise_density, dtype=float), np.asarray(sensor.accel.noise_density, dtype=float)


def coarse_heading_search(record, latitude, sensor, t_end, coarse_bin_s, starts, max_iterations=50):
    """Best (C_nb at t0, bias, error) over a multi-start LM on a coarse exact graph of the data up to t_end."""
    N, vrw = spatial_noise(sensor)
    head = record.head(t_end)
    span = head.duration
    cb = min(coarse_bin_s, max(span / 4.0, 0.01))
    bins = preintegrate(head, cb, gyro_noise_density=N, accel_noise_density=vrw)
    F = SpatialFactors(bins, latitude, sensor, "exact")
    g = F.graph(bins.K)
    best = None
    for psi in np.linspace(-np.pi, np.pi, starts, endpoint=False):
        v0 = F.initial_values(F.level_attitude(psi), np.zeros(3), bins.K)
        res = gtsam.LevenbergMarquardtOptimizer(g, v0, lm_params(max_iterations)).optimize()
        err = g.error(res)
        if best is None or err < best[2]:
            best = (F.nav_attitude(0, res.atRot3(R(0))), np.asarray(res.atVector(B)), err)
    return best


class LevenbergMarquardt(Estimator):
    name = "lm"
    version = "1.0"
    models = ("spatial", "planar")
    summary = "batch MAP smoother: Levenberg-Marquardt over the preintegral pose graph (gtsam; scipy for planar), multi-start"

    def __init__(self, *, model="auto", compensation="exact", bin_s=1.0, starts=4, coarse_bin_s=10.0, max_iterations=100):
        self.model = model
        self.compensation = compensation
        self.bin_s = bin_s
        self.starts = starts
        self.coarse_bin_s = coarse_bin_s
        self.max_iterations = max_iterations

    def _align(self, problem: Problem) -> Estimate:
        if problem.model == "planar":
            return PlanarProblem(problem, self.compensation, self.bin_s).solve_batch(self.starts)
        rec, lat, sensor = problem.record, problem.latitude, problem.sensor
        N, vrw = spatial_noise(sensor)
        bins = preintegrate(rec, self.bin_s, gyro_noise_density=N, accel_noise_density=vrw)
        F = SpatialFactors(bins, lat, sensor, self.compensation)
        out = EstimateBuilder(problem.eval_times, {"compensation": self.compensation, "bin_s": self.bin_s})
        prev = None  # (values, k_end) of the last solve
        for te in problem.eval_times:
            k_end = max(node_at(bins.node_time, te), 1)
            g = F.graph(k_end)
            candidates = []
            C0, bias, _ = coarse_heading_search(rec, lat, sensor, bins.node_time[k_end], self.coarse_bin_s, self.starts)
            candidates.append(F.initial_values(C0, bias, k_end))
            if prev is not None:
                pv, pk = prev
                v = gtsam.Values()
                for k in range(pk + 1):
                    v.insert(R(k), pv.atRot3(R(k)))
                pb = np.asarray(pv.atVector(B))
                v.insert(B, pb)
                v.insert(A, pv.atVector(A))
                F.initial_values(None, pb, k_end, values=v, k_start=pk, Rstart=pv.atRot3(R(pk)).matrix())
                candidates.append(v)
            best, best_err = None, np.inf
            for v0 in candidates:
                res = gtsam.LevenbergMarquardtOptimizer(g, v0, lm_params(self.max_iterations)).optimize()
                err = g.error(res)
                if err < best_err:
                    best, best_err = res, err
            prev = (best, k_end)
            self._report(out, F, g, best, k_end)
        return out.build()

    @staticmethod
    def _report(out: EstimateBuilder, F: SpatialFactors, g, values, k_end: int):
        m = marginal_covariances(g, values, [R(0), R(k_end), B])
        c0, ck, cb = m[R(0)], m[R(k_end)], m[B]
        h0, s0 = heading_with_sigma(F.nav_attitude(0, values.atRot3(R(0))), c0)
        hk, sk = heading_with_sigma(F.nav_attitude(k_end, values.atRot3(R(k_end))), ck)
        out.add(hk, sk, h0, s0, values.atVector(B), np.sqrt(np.abs(np.diag(cb))))
