"""``static-map``: the batch MAP of a platform declared not to turn (the smoothers' declared-static mode).

The declared-static model (``static_model``) on all the data up to each evaluation time, solved by
Gauss–Newton: the problem is linear given the attitude, so one pass of its Kalman filter (filterpy)
with the nominal held fixed is the exact solution of the problem linearised there, with its posterior
covariance; the nominal moves to that solution and the pass is repeated until the attitude moves by
less than ``TOLERANCE_RAD`` (at most ``max_iterations`` passes). The prior stays where the first
nominal put it. Each evaluation time starts from the last one's solution. Batch: every answer uses the
data up to its time, none after.
"""

from __future__ import annotations

import numpy as np

from northbench.scenarios.geometry import exp1, node_at

from . import params as P
from .base import Estimate, EstimateBuilder, Estimator, Problem
from .static_kf import SWAY_DEG, static_model
from .static_model import StaticFilter, check_triads, theta_between

TOLERANCE_RAD = 1e-9


class StaticMAP(Estimator):
    name = "static-map"
    version = "1.0"
    models = ("spatial",)
    summary = "declared-static batch MAP: the zero angular-rate model by Gauss-Newton, each step a filterpy Kalman pass"
    family = "smoother"
    assumes = ("static",)
    param_constraints = {"bin_s": P.BIN_S, "sway_deg": SWAY_DEG, "max_iterations": P.MAX_ITERATIONS}
    expected_failures = {"rotating": "told the platform does not turn: a turn is read as Earth rate (a turn it sees is answered as unknown)"}

    def __init__(self, *, bin_s=1.0, sway_deg=0.0, max_iterations=20):
        self.bin_s = bin_s  # bin length (s)
        self.sway_deg = sway_deg  # declared sway, 1σ per axis at each bin node (deg)
        self.max_iterations = max_iterations  # Gauss–Newton passes per evaluation time

    def _align(self, problem: Problem) -> Estimate:
        check_triads(problem.record)
        model = static_model(problem, self.bin_s, self.sway_deg)
        nodes = node_at(model.node_time, problem.eval_times, first=1)
        C_prior = model.start_attitude(model.start_bins(int(nodes[0])))
        C_lin = C_prior
        out = EstimateBuilder(problem.eval_times, {"bin_s": self.bin_s, "sway_deg": self.sway_deg})
        for K in nodes:
            if model.moved(int(K)):  # the data contradict the declaration: nothing to solve
                out.add(*StaticFilter(model, C_lin).answer(True))
                continue
            for it in range(self.max_iterations):
                f = StaticFilter(model, C_lin, theta_mean=theta_between(C_lin, C_prior))
                f.advance(int(K))
                step = f.kf.x[model.TH]
                C_lin = exp1(step) @ C_lin
                if float(np.linalg.norm(step)) < TOLERANCE_RAD:
                    break
            out.info["iterations"] = it + 1
            out.add(*f.answer(model.moved(int(K))))
        return out.build()
