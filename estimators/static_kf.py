"""``static-kf``: a Kalman filter that is told the platform does not turn (a zero angular-rate update).

The declared-static model (``static_model``): the gyros measure the Earth rate and their bias directly,
the accelerometers the tilt and their bias, each bin a measurement of one fixed attitude, up to a
declared sway of ``sway_deg`` (1σ per axis at each bin node). filterpy's KalmanFilter over bins of
``bin_s``, linearised at a nominal attitude: the first from the first ``static_model.START_S`` seconds
(levelled mean gyro, as ``coarse``), then wherever its estimate has moved far from it
(``static_model.OnlineFilter``). Online: each answer uses the
data up to its time. Judged against the known-rotation bound: it assumes what that bound assumes.
When the integrated gyro shows a turn (``StaticModel.moved``) the answer is "unknown". Streamed by
``static_follower`` (``align --follow``).
"""

from __future__ import annotations

import numpy as np

from northbench.scenarios.geometry import node_at

from . import params as P
from .base import Estimate, EstimateBuilder, Estimator, Problem
from .static_model import OnlineFilter, StaticModel, check_triads, static_bins

SWAY_DEG = P.Interval(0.0, 10.0, unit="deg")


class StaticKF(Estimator):
    name = "static-kf"
    version = "1.0"
    models = ("spatial",)
    summary = "declared-static Kalman filter (filterpy): zero angular-rate update, gyro and accelerometer biases, an optional declared sway"
    online = True
    family = "filter"
    assumes = ("static",)
    param_constraints = {"bin_s": P.BIN_S, "sway_deg": SWAY_DEG}
    expected_failures = {"rotating": "told the platform does not turn: a turn is read as Earth rate (a turn it sees is answered as unknown)"}

    def __init__(self, *, bin_s=1.0, sway_deg=0.0):
        self.bin_s = bin_s  # Kalman step (s)
        self.sway_deg = sway_deg  # declared sway, 1σ per axis at each bin node (deg)

    def _align(self, problem: Problem) -> Estimate:
        check_triads(problem.record)
        model = static_model(problem, self.bin_s, self.sway_deg)
        nodes = node_at(model.node_time, problem.eval_times, first=1)
        f = OnlineFilter(model, model.start_attitude(model.start_bins(int(nodes[0]))))
        out = EstimateBuilder(problem.eval_times, {"bin_s": self.bin_s, "sway_deg": self.sway_deg})
        for K in nodes:
            f.advance(int(K))
            out.add(*f.answer(model.moved(int(K))))
        out.info["reruns"] = f.reruns
        return out.build()

    def follower(self, latitude: float, sensor, first):
        """The same pass fed as a stream delivers bins (``static_follower``)."""
        from .static_follower import StaticFollower

        return StaticFollower(self, latitude, sensor, first)


def static_model(problem: Problem, bin_s: float, sway_deg: float) -> StaticModel:
    return StaticModel(static_bins(problem.record, bin_s, problem.sensor), problem.latitude, problem.sensor, np.radians(sway_deg))

