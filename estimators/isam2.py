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

Relinearisation (``relinearize_threshold``, rad): as the heading is refined every node's attitude moves
with it, so a node is relinearised only when its estimate has left the linearisation point by more
than the threshold; a tight threshold relinearises the whole graph at each small refinement, and the
cost of an update then grows with the length of the record (benchmarks/RESULTS.md, "isam2
relinearisation").

Streaming (``follower``): ``ISAM2Pass`` is the same pass fed bin by bin (estimators.streaming). Once
the heading has settled, a stream keeps the last ``stream_window_s`` of bins in the smoother (gtsam's
IncrementalFixedLagSmoother marginalises older nodes; r_0 and the biases stay), so its memory and the
cost of an update stay bounded over hours; None keeps every bin. A batch run keeps every bin.
"""

from __future__ import annotations

import gtsam
import numpy as np

from northbench.scenarios.geometry import node_at, wrap_angle

from . import params as P
from .base import Estimate, EstimateBuilder, Estimator, Problem, heading_with_sigma
from .heading_search import PROFILE_ABOVE_DEG, CoarseSearch, global_start, honest_sigma, spatial_noise
from .preintegration import preintegrate
from .rigid import RigidProblem
from .spatial_graph import LEVEL_BLOCK, R, SpatialFactors


class ISAM2Smoother(Estimator):
    name = "isam2"
    version = "1.7"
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
        "stream_window_s": P.Interval(0.0, 1e9, open_lo=True, none_ok=True, unit="s"),
    }
    summary = "incremental smoother: gtsam ISAM2 over AHRSFactor preintegrals and levelling factors, updated as the bins arrive"

    def __init__(
        self,
        *,
        compensation="exact",
        bin_s=1.0,
        relinearize_threshold=1e-2,
        relinearize_skip=10,
        check_every_s=60.0,
        settle_sigma_deg=5.0,
        heading_grid=36,
        coarse_bin_s=10.0,
        extra_iterations=2,
        update_bins=10,
        stream_window_s=600.0,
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
        self.stream_window_s = stream_window_s

    def _params(self) -> gtsam.ISAM2Params:
        p = gtsam.ISAM2Params()
        p.setFactorization("QR")
        p.setRelinearizeThreshold(self.relinearize_threshold)
        p.relinearizeSkip = max(1, int(self.relinearize_skip) // int(self.update_bins))  # relinearize_skip counts bins; ISAM2 counts updates
        return p

    def _new_isam(self) -> gtsam.ISAM2:
        return gtsam.ISAM2(self._params())

    def _factors(self, bins, latitude, sensor, cls=SpatialFactors) -> SpatialFactors:
        return cls(bins, latitude, sensor, self.compensation)

    def _preintegrate(self, record, sensor):
        N, vrw = spatial_noise(sensor)
        return preintegrate(record, self.bin_s, gyro_noise_density=N, accel_noise_density=vrw)

    def _align(self, problem: Problem) -> Estimate:
        rec, lat, sensor = problem.record, problem.latitude, problem.sensor
        bins = self._preintegrate(rec, sensor)
        F = self._factors(bins, lat, sensor)
        out = EstimateBuilder(problem.eval_times, {"compensation": self.compensation, "bin_s": self.bin_s})
        search = []

        def coarse():  # the global search on the whole record (it looks only at the data up to each check)
            if not search:
                search.append(CoarseSearch(rec, lat, sensor, self.coarse_bin_s, self.heading_grid, preintegrated=(self.bin_s, bins)))
            return search[0]

        run = ISAM2Pass(self, F, coarse, end=F.bins.K)
        for e in (int(node_at(F.bins.node_time, te, first=1)) for te in problem.eval_times):
            run.advance(e, flush=True)
            out.add(*run.report(e))
        run.advance(F.bins.K)
        return out.build()


class ISAM2Pass:
    """One ISAM2 pass over ``F``'s bins: ``advance(k_end)`` brings bins in up to node k_end, ``report(k)``
    answers at node k. ``coarse()`` returns the global search over the data so far; ``end`` is the
    record's last node when known (a batch run: the global check runs there too)."""

    def __init__(self, est: ISAM2Smoother, F: SpatialFactors, coarse, end: int | None = None, new_isam=None):
        self.est, self.F, self.coarse, self.end = est, F, coarse, end
        self.new_isam = new_isam or est._new_isam
        self.first = first = max(min(2, F.bins.K), 1)  # start once two levelling factors exist
        self.isam = self._rebuild(F.initial_values(F.level_attitude(0.0), np.zeros(3), first), first)
        self.settled = False
        self.next_check = F.bins.node_time[0] + est.check_every_s
        self.checked_at = -1  # node of the last global check
        self.k = first  # next bin to bring in
        self.Rk, self.b = None, None
        self._clear()

    def _clear(self):
        self.pending, self.pending_values, self.remove = gtsam.NonlinearFactorGraph(), gtsam.Values(), []

    def _rebuild(self, values: gtsam.Values, k_end: int, graph=None) -> gtsam.ISAM2:
        """A fresh ISAM2 holding all factors up to node k_end (``graph``, built if not given), linearised at ``values``."""
        isam = self.new_isam()
        isam.update(self.F.graph(k_end) if graph is None else graph, values)
        self._level_from, self._partial = k_end, None
        return isam

    def _flush(self, k_end: int):
        """Bring the levelling of bins not yet in a full block into ISAM2 (a partial block factor,
        replacing the previous partial one) so that an estimate now uses all data up to node k_end."""
        if self._level_from >= k_end:
            return
        g = gtsam.NonlinearFactorGraph()
        g.add(self.F.level(self._level_from, k_end))
        res = self.isam.update(g, gtsam.Values(), [] if self._partial is None else [self._partial])
        self._partial = int(res.getNewFactorsIndices()[0])

    def advance(self, k_end: int, flush: bool = False) -> None:
        """Bins up to node k_end into the smoother; ``flush``: hand ISAM2 everything before an answer at k_end."""
        est, F = self.est, self.F
        for k in range(self.k, k_end):
            if self.Rk is None or (k % est.relinearize_skip == 0 and not self.pending.size()):  # refresh the propagation from the estimate
                self.Rk = self.isam.calculateEstimateRot3(R(k)).matrix()
                self.b = np.asarray(self.isam.calculateEstimateVector(F.bias_key(k)))
            for f in F.gyro(k):
                self.pending.add(f)
            if k + 1 - self._level_from >= LEVEL_BLOCK:  # a full block of levelling factors
                self.pending.add(F.level(self._level_from, k + 1))
                self.remove += [] if self._partial is None else [self._partial]
                self._level_from, self._partial = k + 1, None
            self.Rk = F.step(k, self.Rk, self.b)
            self.pending_values.insert(R(k + 1), gtsam.Rot3(self.Rk))
            F.insert_bias(self.pending_values, k + 1, self.b)
            t_now = F.bins.node_time[k + 1]
            check = not self.settled and (t_now >= self.next_check or k + 1 == self.end)
            if check or (flush and k + 1 == k_end) or (k + 1) % est.update_bins == 0 or k + 1 == self.end:
                self.isam.update(self.pending, self.pending_values, self.remove)
                self._clear()
            if check:
                self.next_check = t_now + est.check_every_s
                self._flush(k + 1)
                self._check(k + 1)
                self.checked_at, self.Rk = k + 1, None
        self.k = max(self.k, k_end)
        if flush and self.pending_values.size():  # bins brought in earlier without an answer
            self.isam.update(self.pending, self.pending_values, self.remove)
            self._clear()

    def _check(self, k_end: int):
        """Compare with the global search on the data so far; rebuild from its solution when that is
        more than 3σ away in heading or fits the graph better than ISAM2's estimate."""
        F, isam = self.F, self.isam
        C0 = F.nav_attitude(0, isam.calculateEstimateRot3(R(0)))
        h, s = heading_with_sigma(C0, _cov(isam, R(0)))
        Cg, bg, ag, _ = global_start(self.coarse(), RigidProblem(F, k_end), F.bins.node_time[k_end])
        v = F.initial_values(Cg, bg, k_end, accel_bias=ag)
        hg = heading_with_sigma(Cg, np.zeros((3, 3)))[0]
        d = abs(float(wrap_angle(hg - h)))
        g = F.graph(k_end)
        if (np.isfinite(s) and d > 3.0 * s) or g.error(v) < g.error(isam.calculateEstimate()):
            self.isam = isam = self._rebuild(v, k_end, g)
            h, s = heading_with_sigma(F.nav_attitude(0, isam.calculateEstimateRot3(R(0))), _cov(isam, R(0)))
        self.settled = bool(np.isfinite(s) and s < np.radians(self.est.settle_sigma_deg))

    def report(self, k: int):
        """(heading, σ, initial heading, σ, gyro bias, σ) at node k ≤ the last node brought in."""
        F = self.F
        if k > self.first:  # (answers at the first nodes come before any bin is brought in)
            self._flush(k)
            if not self.settled and self.checked_at != k:  # never report a local minimum the global search would reject
                self._check(k)
                self.checked_at = k
            self.Rk = None
        isam = self.isam
        for _ in range(self.est.extra_iterations):  # relinearise what the last updates moved
            isam.update()
        R0, Rk = isam.calculateEstimateRot3(R(0)), isam.calculateEstimateRot3(R(k))
        h0, s0 = heading_with_sigma(F.nav_attitude(0, R0), _cov(isam, R(0)))
        hk, sk = heading_with_sigma(F.nav_attitude(k, Rk), _cov(isam, R(k)))
        if not (np.isfinite(s0) and s0 <= np.radians(PROFILE_ABOVE_DEG)):  # weakly observable: the profile's σ
            s0p = honest_sigma(self.coarse(), F.bins.node_time[k], h0, s0)
            if s0p > s0:
                sk = sk * s0p / s0 if np.isfinite(s0) and s0 > 0 else s0p
                s0 = s0p
        bk = F.bias_key(k)
        cb = _cov(isam, bk)
        return hk, sk, h0, s0, isam.calculateEstimateVector(bk), np.sqrt(np.abs(np.diag(cb)))


def _cov(isam, key) -> np.ndarray:
    try:
        return isam.marginalCovariance(key)
    except RuntimeError:
        return np.full((3, 3), np.inf)
