"""The built-in followers: the estimators' own passes fed as a stream delivers bins (estimators.streaming).

``FilterFollower`` runs a filter's ``Bank`` over models that hold only the bins not yet run (the filters'
memory is flat); ``ISAM2Follower`` runs ``isam2.ISAM2Pass`` over a ``GrowingFactors`` graph, and once
the heading has settled keeps ``stream_window_s`` of bins in the smoother. Nothing here makes a batch
result: the batch estimators do not import this module.
"""

from __future__ import annotations

import gtsam
import numpy as np

from northbench.scenarios.geometry import wrap_angle
from northbench.scenarios.record import ImuRecord

from .base import resolve_model
from .ekf import _FilterBase, heading_hypotheses_for
from .filter_bank import Bank, check_params, resolve_initial_heading
from .filter_planar import PlanarModel
from .filter_spatial import SpatialModel
from .growing_graph import GrowingFactors
from .heading_search import CoarseSearch
from .isam2 import ISAM2Pass, ISAM2Smoother
from .spatial_graph import A, B, C, R, SpatialFactors
from .streaming import BinStream, Follower, Snapshot


class FilterFollower(Follower):
    """A filter bank run as the bins arrive: ``Bank.advance`` over models that hold only the bins not yet run."""

    def __init__(self, est: _FilterBase, latitude: float, sensor, first):
        super().__init__(est)
        check_params(est.compensation, est.bin_s, est.process_noise_scale)
        self.latitude, self.sensor = latitude, sensor
        self.cls = PlanarModel if resolve_model(first, est.model) == "planar" else SpatialModel
        self.new_step, self.component_report = est._stepping()
        self.stream = BinStream(first, float(est.bin_s))
        self.bank = None
        self._advance()

    def _preintegrate(self, record):
        return self.cls.preintegrate(record, self.sensor, float(self.estimator.bin_s), self.latitude)

    def _advance(self, final: bool = False):
        bins = self.stream.take(self._preintegrate, final)
        if bins is None:
            return
        est = self.estimator
        if self.bank is None:
            psi0, s0 = resolve_initial_heading(est.initial_heading_deg, est.initial_heading_sigma_deg)
            mdl = self.cls(bins, self.latitude, self.sensor, est.compensation, psi0, s0, float(est.process_noise_scale))
            self.bank = Bank(mdl, heading_hypotheses_for(est, mdl), self.new_step, self.component_report)
        else:
            self.bank.model.set_bins(bins, self.bank.model.K)
        self.bank.advance(self.bank.model.K)

    def nodes(self) -> int:
        return 0 if self.bank is None else self.bank.k

    def _push(self, chunk):
        self.stream.push(chunk)
        self._advance()

    def _finish(self):
        self._advance(final=True)

    def _snapshot(self, cheap: bool = False):
        if self.bank is None or self.bank.k < 1:
            return None
        h, s, h0, s0, b, bs = self.bank.report()
        return Snapshot(self.bank.model.node_time(self.bank.k), float(wrap_angle(h)), s, float(wrap_angle(h0)), s0,
                        np.asarray(b, dtype=float), np.asarray(bs, dtype=float), self.bank.summary())


class ISAM2Follower(Follower):
    """``ISAM2Pass`` fed as the bins arrive. Until the heading settles the raw samples are kept, for the
    global search over the data so far; once it has settled only the bin being filled is held."""

    def __init__(self, est: ISAM2Smoother, latitude: float, sensor, first):
        super().__init__(est)
        if est.compensation not in ("exact", "zeroth"):
            raise ValueError(f"compensation must be 'exact' or 'zeroth', got {est.compensation!r}")
        self.latitude, self.sensor = latitude, sensor
        self.stream = BinStream(first, float(est.bin_s))
        self.raw = [first]  # the samples so far, while the global search may still be needed
        self._search, self._search_end = None, None
        self.run = None
        self._advance()

    def _coarse(self):
        """The global search over the data up to the last node in the graph (it looks only at the data up
        to each check, as the batch run's search over the whole record does)."""
        t_end = float(self.run.F.bins.node_time[-1])
        if self.raw is not None and (self._search is None or self._search_end != t_end):
            rec = _joined(self.raw).head(t_end)
            est = self.estimator
            self._search = CoarseSearch(rec, self.latitude, self.sensor, est.coarse_bin_s, est.heading_grid)
            self._search_end = t_end
        return self._search

    def _advance(self, final: bool = False):
        bins = self.stream.take(lambda rec: self.estimator._preintegrate(rec, self.sensor), final)
        if bins is not None:
            if self.run is None:
                F = self.estimator._factors(bins, self.latitude, self.sensor, GrowingFactors)
                self.run = ISAM2Pass(self.estimator, F, self._coarse, new_isam=lambda: LaggedISAM2(self.estimator._params(), F))
            else:
                self.run.F.extend(bins)
            self.run.advance(self.run.F.bins.K)
            if self.raw is None:  # settled: no full graph is built again; the next factors need the bins
                self.run.F.forget_before(self.run._level_from)  # from the levelling block being filled on
        self._settle()

    def _settle(self):
        """Once settled the global search is not run again: the raw samples go, and the smoother keeps
        ``stream_window_s`` of bins (older ones are marginalised; the initial attitude and the biases stay)."""
        run = self.run
        if run is not None and run.settled and self.raw is not None:
            self.raw = None
            if self.estimator.stream_window_s is not None:
                run.isam.set_lag(float(self.estimator.stream_window_s))

    def nodes(self) -> int:
        return 0 if self.run is None else self.run.F.bins.K

    def _push(self, chunk):
        self.stream.push(chunk)
        if self.raw is not None:
            self.raw.append(chunk)
        self._advance()

    def _finish(self):
        self._advance(final=True)

    def _snapshot(self, cheap: bool = False):
        run = self.run
        if run is None:
            return None
        k = run.F.bins.K
        run.advance(k, flush=True)
        if cheap and not run.settled and run.checked_at >= 0 and run.F.bins.node_time[k] - run.F.bins.node_time[run.checked_at] < self.estimator.check_every_s:
            run.checked_at = k  # polled: no global check before this answer (one ran within check_every_s)
        h, s, h0, s0, b, bs = run.report(k)
        self._settle()
        return Snapshot(float(run.F.bins.node_time[k]), float(wrap_angle(h)), float(s), float(wrap_angle(h0)), float(s0),
                        np.asarray(b, dtype=float), np.asarray(bs, dtype=float), {"settled": run.settled})


class LaggedISAM2:
    """gtsam's IncrementalFixedLagSmoother behind the ISAM2 calls ``ISAM2Pass`` makes. Each node r_k is
    stamped with its time; r_0 and the biases are stamped with the newest time at every update, so they
    are never old. ``set_lag(s)``: from the next update, nodes more than s behind the newest are
    marginalised (no lag until then)."""

    KEEP = (R(0), A, B, C)

    def __init__(self, params: gtsam.ISAM2Params, F: SpatialFactors):
        self.smoother = gtsam.IncrementalFixedLagSmoother(1e12, params)
        self.F = F
        self.t_newest = float(F.bins.node_time[0])

    def set_lag(self, lag_s: float) -> None:
        self.smoother.setSmootherLag(lag_s)

    def update(self, graph=None, values=None, remove=None):
        values = gtsam.Values() if values is None else values
        stamps = {}
        for key in values.keys():
            if key not in self.KEEP:
                t = float(self.F.bins.node_time[gtsam.symbolIndex(key)])
                stamps[key] = t
                self.t_newest = max(self.t_newest, t)
        for key in self.KEEP:
            if key in stamps or self.smoother.getLinearizationPoint().exists(key) or values.exists(key):
                stamps[key] = self.t_newest
        self.smoother.update(gtsam.NonlinearFactorGraph() if graph is None else graph, values, stamps, list(remove or []))
        return self.smoother.getISAM2Result()

    def calculateEstimate(self):
        return self.smoother.calculateEstimate()

    def calculateEstimateRot3(self, key):
        return self.smoother.calculateEstimateRot3(key)

    def calculateEstimateVector(self, key):
        return self.smoother.calculateEstimateVector(key)

    def marginalCovariance(self, key):
        return self.smoother.marginalCovariance(key)


def _joined(parts):
    if len(parts) > 1:
        first = parts[0]
        parts[:] = [ImuRecord(np.concatenate([p.time for p in parts]), np.concatenate([p.gyro for p in parts]),
                              np.concatenate([p.accel for p in parts]), first.gyro_axes, first.accel_axes, dict(first.meta))]
    return parts[0]
