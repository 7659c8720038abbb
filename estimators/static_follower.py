"""``static-kf`` streamed: its Kalman pass fed as a stream delivers bins (estimators.streaming).

The declared-static model takes the bins as they arrive (``StaticModel.append``). The filter starts
once ``static_model.START_S`` of data are in, from the nominal the batch run takes there; an answer
asked for before then is a pass over the bins so far, as the batch run on that prefix makes it. The
model keeps each bin's gyro rotation vector (for the test of a turn), 24 bytes a bin.
"""

from __future__ import annotations

import numpy as np

from northbench.scenarios.geometry import wrap_angle

from .static_model import OnlineFilter, StaticModel, check_triads, static_bins
from .streaming import BinStream, Follower, Snapshot


class StaticFollower(Follower):
    def __init__(self, est, latitude: float, sensor, first):
        super().__init__(est)
        check_triads(first)
        self.latitude, self.sensor = latitude, sensor
        self.stream = BinStream(first, float(est.bin_s))
        self.model, self.filter = None, None
        self._advance()

    def _preintegrate(self, record):
        return static_bins(record, float(self.estimator.bin_s), self.sensor)

    def _advance(self, final: bool = False):
        bins = self.stream.take(self._preintegrate, final)
        if bins is None:
            return
        if self.model is None:
            self.model = StaticModel(bins, self.latitude, self.sensor, np.radians(self.estimator.sway_deg))
        else:
            self.model.append(bins)
        m = self.model
        if self.filter is None and m.start_bins(m.K) < m.K:  # START_S of data are in
            self.filter = OnlineFilter(m, m.start_attitude(m.start_bins(m.K)))
        if self.filter is not None:
            self.filter.advance(m.K)

    def _push(self, chunk):
        self.stream.push(chunk)
        self._advance()

    def _finish(self):
        self._advance(final=True)

    def nodes(self) -> int:
        return 0 if self.model is None else self.model.K

    def _snapshot(self, cheap: bool = False):
        m = self.model
        if m is None or m.K < 1:
            return None
        f = self.filter
        if f is None:  # before START_S: the batch run on this prefix starts from all of it
            f = OnlineFilter(m, m.start_attitude(m.K))
            f.advance(m.K)
        h, s, h0, s0, b, bs = f.answer(m.moved(m.K))
        return Snapshot(float(m.node_time[m.K]), float(wrap_angle(h)), s, float(wrap_angle(h0)), s0, np.asarray(b, dtype=float), np.asarray(bs, dtype=float), {})
