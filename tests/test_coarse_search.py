"""The multi-start of the smoothers (estimators.lm.CoarseSearch, shared by lm and isam2) must optimise from
its starts. Known defect, kept visible until fixed: gtsam's default Levenberg–Marquardt damping (λ·I with
λ ≤ 1e5) is negligible against the Hessian of a low-noise tactical problem (entries up to ~1e11), every trial
step raises the cost and the optimiser returns its start after 0 iterations — even a start at the true
heading. Marquardt scaling (``LevenbergMarquardtParams.setDiagonalDamping(True)``) or a larger
``lambdaUpperBound`` lets it move. Fixing it changes lm's and isam2's numbers (versions, reports)."""

from __future__ import annotations

import gtsam
import numpy as np
import pytest

from estimators.lm import CoarseSearch, lm_params, node_at
from scenarios import ScenarioSpec, generate


@pytest.mark.xfail(strict=True, reason="lm_params: gtsam's default LM damping cannot shorten the step (see module docstring)")
def test_coarse_search_optimises_from_the_true_heading_at_low_noise():
    spec = ScenarioSpec(motion="random-yaw", bandwidth=5, latitude_deg=40, duration_s=60, rate_hz=100, grade="tactical", gyro_axes="xyz", gyro_sigma_deg_h=0.3, heading_deg=0.0)
    rec, truth = generate(spec, 1)
    search = CoarseSearch(rec, truth.latitude, truth.sensor, 10.0, 4)
    k = max(node_at(search.bins.node_time, 30.0), 1)
    g = search.F.graph(k)
    v0 = search.F.initial_values(search.F.level_attitude(0.0), np.zeros(3), k)
    opt = gtsam.LevenbergMarquardtOptimizer(g, v0, lm_params(50))
    res = opt.optimize()
    # the start is the true heading with zero bias: the minimum is near and much lower (cost 344 -> < 2
    # with Marquardt scaling on this record)
    assert opt.iterations() > 0
    assert g.error(res) < 0.1 * g.error(v0)
