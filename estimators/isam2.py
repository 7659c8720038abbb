"""``isam2``: incremental smoothing (gtsam ISAM2) over the preintegral pose graph.

The same factors as ``lm`` (``spatial_graph``): zeroth-order compensation through the additive
factor of eq. 14 (``ZerothGyro``), exact compensation through the inertial-frame formulation (stock
AHRSFactor with zero omegaCoriolis and a levelling reference turning with the Earth). Bias is a
variable; ISAM2 uses QR factorisation (Cholesky raises IndeterminateSystemException while heading is
barely observable). One gyro factor and one new node per bin, handed to ISAM2 ``update_bins`` bins at a
time (one ISAM2 update costs about as much for one bin as for ten) and always before an estimate or a
global check; the levelling factors enter in blocks of ``LEVEL_BLOCK`` bins, and before every estimate
the bins not yet in a block are added as a partial block (replaced when the block completes), so each
estimate uses all data so far.

Convergence from any initial heading: ISAM2 starts with heading 0. Gauss–Newton cannot leave the
antipode of the true heading (the Earth-rate gradient vanishes there), so at checkpoints (every
``check_every_s`` of data, and before every estimate, until the heading σ falls below
``settle_sigma_deg``) the global search ``lm`` uses runs on the data so far (``lm.global_start``); if
its heading is more than 3σ from ISAM2's, or it fits the graph better, the smoother is rebuilt from
that solution. This is online: it uses only the data so far.
"""

from __future__ import annotations

import gtsam
import numpy as np

from . import params as P
from .base import Estimate, EstimateBuilder, Estimator, Problem, heading_with_sigma
from .lm import CoarseSearch, global_start, honest_sigma, node_at, spatial_noise
from .preintegration import preintegrate
from .rigid import RigidProblem
from .spatial_graph import B, LEVEL_BLOCK, R, SpatialFactors


class ISAM2Smoother(Estimator):
    name = "isam2"
    version = "1.4"
    models = ("spatial",)
    online = True
    family = "smoother"
    param_constraints = {
        "compensation": P.COMPENSATION,
        "bin_s": P.BIN_S,
        "relinearize_threshold": P.Interval(0.0, 1.0, open_lo=True),
        "relinearize_skip": P.Interval(1, 10000, integer=True),
        "check_every_s": P.Interval(0.0, 86400.0, open_lo=True, unit="s"),
        "settle_sigma_deg": P.Interval(0.0, 180.0, open_lo=True, unit="deg"),
        "heading_grid": P.HEADING_GRID,
        "coarse_bin_s": P.COARSE_BIN_S,
        "extra_iterations": P.Interval(0, 100, integer=True),
        "update_bins": P.Interval(1, 10000, integer=True),
    }
    summary = "incremental smoother: gtsam ISAM2 over AHRSFactor preintegrals and levelling factors, updated as the bins arrive"

    def __init__(
        self,
        *,
        compensation="exact",
        bin_s=1.0,
        relinearize_threshold=1e-3,
        relinearize_skip=10,
        check_every_s=60.0,
        settle_sigma_deg=5.0,
        heading_grid=36,
        coarse_bin_s=10.0,
        extra_iterations=2,
        update_bins=10,
    ):
        self.compensation = compensation
        self.bin_s = bin_s
        self.relinearize_threshold = relinearize_threshold
        self.relinearize_skip = relinearize_skip
        self.check_every_s = check_every_s
        self.settle_sigma_deg = settle_sigma_deg
        self.heading_grid = heading_grid
        self.coarse_bin_s = coarse_bin_s
        self.extra_iterations = extra_iterations
        self.update_bins = update_bins

    def _new_isam(self) -> gtsam.ISAM2:
        p = gtsam.ISAM2Params()
        p.setFactorization("QR")
        p.setRelinearizeThreshold(self.relinearize_threshold)
        p.relinearizeSkip = max(1, int(self.relinearize_skip) // int(self.update_bins))  # relinearize_skip counts bins; ISAM2 counts updates
        return gtsam.ISAM2(p)

    def _rebuild(self, F: SpatialFactors, values: gtsam.Values, k_end: int, graph=None) -> gtsam.ISAM2:
        """A fresh ISAM2 holding all factors up to node k_end (``graph``, built if not given), linearised at ``values``."""
        isam = self._new_isam()
        isam.update(F.graph(k_end) if graph is None else graph, values)
        self._level_from, self._partial = k_end, None
        return isam

    def _flush(self, F: SpatialFactors, isam, k_end: int):
        """Bring the levelling of bins not yet in a full block into ISAM2 (a partial block factor,
        replacing the previous partial one) so that an estimate now uses all data up to node k_end."""
        if self._level_from >= k_end:
            return
        g = gtsam.NonlinearFactorGraph()
        g.add(F.level(self._level_from, k_end))
        res = isam.update(g, gtsam.Values(), [] if self._partial is None else [self._partial])
        self._partial = int(res.getNewFactorsIndices()[0])

    def _align(self, problem: Problem) -> Estimate:
        rec, lat, sensor = problem.record, problem.latitude, problem.sensor
        N, vrw = spatial_noise(sensor)
        bins = preintegrate(rec, self.bin_s, gyro_noise_density=N, accel_noise_density=vrw)
        F = SpatialFactors(bins, lat, sensor, self.compensation)
        out = EstimateBuilder(problem.eval_times, {"compensation": self.compensation, "bin_s": self.bin_s})
        eval_nodes = [max(node_at(bins.node_time, te), 1) for te in problem.eval_times]
        first = max(min(2, bins.K), 1)  # start once two levelling factors exist
        isam = self._rebuild(F, F.initial_values(F.level_attitude(0.0), np.zeros(3), first), first)
        settled = False
        search = None
        next_check = bins.node_time[0] + self.check_every_s
        checked_at = -1  # node of the last global check
        ei = 0
        self._search = None
        self._args = (rec, lat, sensor)
        while ei < len(eval_nodes) and eval_nodes[ei] <= first:
            self._report(out, F, isam, eval_nodes[ei])
            ei += 1
        Rk, b = None, None
        pending, pending_values, remove = gtsam.NonlinearFactorGraph(), gtsam.Values(), []
        for k in range(first, bins.K):
            if Rk is None or (k % self.relinearize_skip == 0 and not pending.size()):  # refresh the propagation from the estimate
                Rk = isam.calculateEstimateRot3(R(k)).matrix()
                b = np.asarray(isam.calculateEstimateVector(B))
            for f in F.gyro(k):
                pending.add(f)
            if k + 1 - self._level_from >= LEVEL_BLOCK:  # a full block of levelling factors
                pending.add(F.level(self._level_from, k + 1))
                remove += [] if self._partial is None else [self._partial]
                self._level_from, self._partial = k + 1, None
            Rk = F.step(k, Rk, b)
            pending_values.insert(R(k + 1), gtsam.Rot3(Rk))
            t_now = bins.node_time[k + 1]
            check = not settled and (t_now >= next_check or k + 1 == bins.K)
            report = ei < len(eval_nodes) and eval_nodes[ei] <= k + 1
            if check or report or (k + 1) % self.update_bins == 0 or k + 1 == bins.K:
                isam.update(pending, pending_values, remove)
                pending, pending_values, remove = gtsam.NonlinearFactorGraph(), gtsam.Values(), []
            if check:
                next_check = t_now + self.check_every_s
                search = search or self._coarse()
                self._flush(F, isam, k + 1)
                isam, settled = self._check(F, isam, search, k + 1)
                checked_at, Rk = k + 1, None
            while ei < len(eval_nodes) and eval_nodes[ei] <= k + 1:
                self._flush(F, isam, k + 1)
                if not settled and checked_at != k + 1:  # never report a local minimum the global search would reject
                    search = search or self._coarse()
                    isam, settled = self._check(F, isam, search, k + 1)
                    checked_at = k + 1
                self._report(out, F, isam, eval_nodes[ei])
                Rk = None
                ei += 1
        return out.build()

    def _coarse(self) -> CoarseSearch:
        if self._search is None:
            self._search = CoarseSearch(*self._args, self.coarse_bin_s, self.heading_grid)
        return self._search

    def _check(self, F, isam, search, k_end):
        """Compare with the global search on the data so far; rebuild from its solution when that is
        more than 3σ away in heading or fits the graph better than ISAM2's estimate."""
        C0 = F.nav_attitude(0, isam.calculateEstimateRot3(R(0)))
        h, s = heading_with_sigma(C0, _cov(isam, R(0)))
        Cg, bg, ag, _ = global_start(search, RigidProblem(F, k_end), F.bins.node_time[k_end])
        v = F.initial_values(Cg, bg, k_end, accel_bias=ag)
        hg = heading_with_sigma(Cg, np.zeros((3, 3)))[0]
        d = abs(np.angle(np.exp(1j * (hg - h))))
        g = F.graph(k_end)
        if (np.isfinite(s) and d > 3.0 * s) or g.error(v) < g.error(isam.calculateEstimate()):
            isam = self._rebuild(F, v, k_end, g)
            h, s = heading_with_sigma(F.nav_attitude(0, isam.calculateEstimateRot3(R(0))), _cov(isam, R(0)))
        return isam, bool(np.isfinite(s) and s < np.radians(self.settle_sigma_deg))

    def _report(self, out: EstimateBuilder, F: SpatialFactors, isam, k: int):
        for _ in range(self.extra_iterations):  # relinearise what the last updates moved
            isam.update()
        R0, Rk = isam.calculateEstimateRot3(R(0)), isam.calculateEstimateRot3(R(k))
        h0, s0 = heading_with_sigma(F.nav_attitude(0, R0), _cov(isam, R(0)))
        hk, sk = heading_with_sigma(F.nav_attitude(k, Rk), _cov(isam, R(k)))
        if not (np.isfinite(s0) and s0 <= np.radians(5.0)):
            s0p = honest_sigma(self._coarse(), F.bins.node_time[k], h0, s0)
            if s0p > s0:
                sk = sk * s0p / s0 if np.isfinite(s0) and s0 > 0 else s0p
                s0 = s0p
        cb = _cov(isam, B)
        out.add(hk, sk, h0, s0, isam.calculateEstimateVector(B), np.sqrt(np.abs(np.diag(cb))))


def _cov(isam, key) -> np.ndarray:
    try:
        return isam.marginalCovariance(key)
    except RuntimeError:
        return np.full((3, 3), np.inf)
