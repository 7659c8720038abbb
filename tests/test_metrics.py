"""compare.metrics against hand-computed values."""

import math

import numpy as np
import pandas as pd
import pytest

from northbench.compare import metrics as M

R = np.radians


def test_wrap_deg_half_open_interval():
    got = M.wrap_deg([180.0, -180.0, 540.0, -190.0, 190.0, 0.0, 359.0, -360.0])
    assert got.tolist() == [180.0, 180.0, 180.0, 170.0, -170.0, 0.0, -1.0, 0.0]


def test_heading_error_wraps_across_180():
    # estimate 179°, truth −179°: the error is −2°, not 358°; and the other way round +2°
    assert M.heading_error_deg(R(179.0), R(-179.0)) == pytest.approx(-2.0, abs=1e-12)
    assert M.heading_error_deg(R(-179.0), R(179.0)) == pytest.approx(2.0, abs=1e-12)
    assert M.heading_error_deg(R(10.0), R(-170.0)) == pytest.approx(180.0)  # exactly opposite → +180
    assert M.heading_error_deg(R(-170.0), R(10.0)) == pytest.approx(180.0)
    assert M.heading_error_deg(R(30.0) + 4 * np.pi, R(20.0)) == pytest.approx(10.0)


def test_nees_hand_values():
    assert M.nees(2.0, 1.0) == 4.0
    assert M.nees(-0.3, 0.1) == pytest.approx(9.0)
    out = M.nees([1.0, 1.0, np.nan, 1.0], [np.inf, 0.0, 1.0, 2.0])
    assert np.isnan(out[:3]).all() and out[3] == 0.25


def test_converged_needs_3_sigma_and_threshold():
    assert M.converged(0.5, 0.2)  # 0.5 <= 0.6 and <= 1
    assert not M.converged(0.7, 0.2)  # beyond 3 sigma
    assert not M.converged(1.5, 1.0)  # within 3 sigma, beyond 1 deg
    assert M.converged(1.5, 1.0, threshold_deg=2.0)
    assert not M.converged(0.1, np.inf)  # an infinite sigma is not a converged estimate
    assert not M.converged(np.nan, 1.0)
    assert M.converged(-0.8, 0.3)


def test_bias_remaining_horizontal_axes():
    # truth [1, 0, 5], estimate [0.5, 0, 0]: horizontal |(-0.5, 0)| / |(1, 0)| = 50 %; z ignored
    assert M.bias_remaining_pct([0.5, 0.0, 0.0], [1.0, 0.0, 5.0])[0] == pytest.approx(50.0)
    # truth [3, 4, 0], estimate 0: nothing corrected → 100 %
    assert M.bias_remaining_pct([0, 0, 0], [3.0, 4.0, 0.0])[0] == pytest.approx(100.0)
    # planar x–z pair: only x counts
    assert M.bias_remaining_pct([2.0, 9.0, 0.0], [4.0, -1.0, 1.0], axes=(True, False, True))[0] == pytest.approx(50.0)
    assert np.isnan(M.bias_remaining_pct([1.0, 0, 0], [0.0, 0.0, 1.0])[0])


def test_run_metrics_hand_computed():
    t = np.array([30.0, 60.0])
    b_true = np.array([[1e-6, -2e-6, 3e-6]] * 2)
    b_est = b_true + np.array([[1e-6, 0.0, 0.0], [0.0, 0.0, 0.0]])
    m = M.run_metrics(
        t,
        heading=R([179.5, 100.2]),
        heading_sigma=R([1.0, 0.1]),
        initial_heading=R([-179.0, -179.8]),
        initial_heading_sigma=R([2.0, 0.1]),
        gyro_bias=b_est,
        wall_time=[0.5, 2.0],
        true_heading=R([-179.5, 100.0]),
        true_initial_heading=R(179.0),
        true_gyro_bias=b_true,
        threshold_deg=1.0,
    )
    assert m["heading_err_deg"] == pytest.approx([-1.0, 0.2])
    assert m["initial_heading_err_deg"] == pytest.approx([2.0, 1.2])
    assert m["heading_sigma_deg"] == pytest.approx([1.0, 0.1])
    assert m["nees"] == pytest.approx([1.0, 4.0])
    assert m["nees_initial"] == pytest.approx([1.0, 144.0])
    assert m["converged"].tolist() == [True, True]  # |−1| <= 3 and <= 1; 0.2 <= 0.3
    assert m["converged_initial"].tolist() == [False, False]  # 2 > 1 deg; 1.2 > 0.3
    assert m["failed"].tolist() == [False, False]
    assert m["bias_err_deg_h_x"] == pytest.approx([1e-6 * M.RAD_S_TO_DEG_H, 0.0])
    assert m["bias_err_deg_h_y"] == pytest.approx([0.0, 0.0])
    assert m["bias_remaining_pct"] == pytest.approx([100 * 1e-6 / math.hypot(1e-6, 2e-6), 0.0])
    assert m["real_time_factor"] == pytest.approx([60.0, 30.0])
    assert m["wall_time_s"].tolist() == [0.5, 2.0]


def test_run_metrics_non_finite_estimate_fails():
    m = M.run_metrics(
        [10.0],
        heading=[np.nan],
        heading_sigma=[0.1],
        initial_heading=[0.0],
        initial_heading_sigma=[0.1],
        gyro_bias=np.zeros((1, 3)),
        wall_time=[0.1],
        true_heading=[0.0],
        true_initial_heading=0.0,
        true_gyro_bias=np.zeros((1, 3)),
        gyro_axes=(True, False, True),
    )
    assert m["failed"].tolist() == [True]
    assert np.isnan(m["bias_err_deg_h_y"][0])


def test_aggregates_hand_values():
    assert M.rms([3.0, 4.0]) == pytest.approx(math.sqrt(12.5))
    assert M.rms([3.0, np.nan, 4.0]) == pytest.approx(math.sqrt(12.5))  # non-finite values are left out
    assert M.median_abs([-1.0, 2.0, -3.0]) == 2.0
    assert M.p95_abs(np.arange(101.0)) == pytest.approx(95.0)
    assert M.failure_rate([True, False, False, False]) == 0.25
    assert M.efficiency(0.5, 1.0) == 0.5
    assert math.isnan(M.efficiency(np.inf, 1.0))
    assert M.rms_bound([0.1, 0.3]) == pytest.approx(np.sqrt(0.05))


def test_bootstrap_is_deterministic_and_brackets_the_statistic():
    x = np.random.default_rng(3).normal(size=200)
    a = M.bootstrap_ci(x, M.rms, n_boot=500)
    b = M.bootstrap_ci(x, M.rms, n_boot=500)
    assert a == b
    assert a[0] < M.rms(x) < a[1]
    assert np.isnan(M.bootstrap_ci([1.0], M.rms)[0])


def test_chi2_band_values():
    lo, hi = M.chi2_band(1)
    assert lo == pytest.approx(0.000982, rel=1e-3) and hi == pytest.approx(5.0239, rel=1e-4)
    lo, hi = M.chi2_band(100)
    assert lo == pytest.approx(74.222 / 100, rel=1e-4) and hi == pytest.approx(129.561 / 100, rel=1e-4)


def test_nees_of_calibrated_gaussian_estimator_is_one():
    rng = np.random.default_rng(11)
    n = 2000
    sigma = rng.uniform(0.05, 3.0, n)  # each run its own sigma, errors drawn at that sigma
    err = sigma * rng.standard_normal(n)
    s = M.nees_summary(M.nees(err, sigma))
    assert s["nees_lo"] < 1.0 < s["nees_hi"]
    assert s["consistent"] and s["nees_mean"] == pytest.approx(1.0, abs=0.1)
    over = M.nees_summary(M.nees(err, sigma / 2))  # an overconfident estimator: NEES ≈ 4
    assert not over["consistent"] and over["nees_mean"] > over["nees_hi"]


def test_summarize_per_point_and_estimator():
    rows = []
    for est, errs in (("a", [1.0, -1.0]), ("b", [3.0, 4.0])):
        for i, e in enumerate(errs):
            for t in (10.0, 20.0):
                rows.append(
                    dict(point="{}", estimator=est, seed_index=i, t_s=t, initial_heading_err_deg=e, heading_err_deg=e, crlb_initial_heading_deg=0.5,
                         crlb_heading_deg=0.5, nees=1.0, nees_initial=1.0, failed=est == "b", bias_remaining_pct=50.0, wall_time_s=0.1)
                )
    s = M.summarize(pd.DataFrame(rows))
    assert list(s["estimator"]) == ["a", "b"] and (s["t_s"] == 20.0).all()
    a, b = s.iloc[0], s.iloc[1]
    assert a["runs"] == 2 and a["rms_initial_deg"] == pytest.approx(1.0) and a["efficiency_initial"] == pytest.approx(0.5)
    assert b["rms_initial_deg"] == pytest.approx(math.sqrt(12.5)) and b["failure_rate"] == 1.0 and a["failure_rate"] == 0.0
    assert len(M.summarize(pd.DataFrame(rows), at="all")) == 4
