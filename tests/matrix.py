"""The scenario matrix as data: scenario × estimator × expected bound, or a declared expected failure.

Adding a scenario or an estimator adds rows here, not test functions (tests/test_matrix.py).
Each row: an id, scenario keys (scenarios.ScenarioSpec), the estimator and its hyper-parameters, the
number of runs (uniformly random true heading unless the scenario fixes it), the metric and its limit.

Metrics (initial heading at the last sample, over the runs). The bound is the one of what the
estimator assumes (the known-rotation bound for an estimator that assumes a static platform), taken as
√(mean bound²) over the runs:
- "rms/crlb"          lower ≤ RMS / bound ≤ limit, lower = √(χ²_{0.001}(n)/n): an efficient estimator's
                      RMS over n runs falls below it with probability 0.001, so an estimator that leaks
                      the truth or beats the bound fails; and the mean NEES inside its two-sided 99.9%
                      χ² band (σ honest in both directions)
- "rms/static"        the same, with the analytic static error sqrt(σ_b² + N²/T)/Ω_h (two gyros) as the
                      bound: the closed form of the known-rotation bound on a static platform
- "rms/crlb>="        RMS error / bound ≥ limit (a loss that must show, e.g. the integration limit)
"""

TACTICAL = {"grade": "tactical", "latitude_deg": 40.0, "duration_s": 600.0, "rate_hz": 100.0}
CAROUSEL = {**TACTICAL, "motion": "carousel", "yaw_rate_deg_s": 6.0}
RANDOM_YAW = {**TACTICAL, "motion": "random-yaw", "bandwidth": 5.0}
STATIC_NAV = {"motion": "static", "grade": "navigation", "latitude_deg": 40.0, "duration_s": 600.0, "rate_hz": 100.0}
# 30 min of tactical random yaw with a Gauss–Markov bias instability (σ 0.3°/h, τ 300 s) on top of the
# turn-on bias: every family and the bound carry the same time-varying bias (scenarios.bias_model)
BIAS_INSTABILITY = {**RANDOM_YAW, "duration_s": 1800.0, "gyro_instability_deg_h": 0.3, "gyro_correlation_time_s": 300.0}

RUNS = 50

ROWS = [
    # the smoothers reach the bound (issue: lm and isam2 ≤ 1.2 × CRLB, ≥ 50 runs)
    ("carousel-lm", CAROUSEL, "lm", {}, RUNS, "rms/crlb", 1.2),
    ("carousel-isam2", CAROUSEL, "isam2", {}, RUNS, "rms/crlb", 1.2),
    ("random-yaw-lm", RANDOM_YAW, "lm", {}, RUNS, "rms/crlb", 1.2),
    ("random-yaw-isam2", RANDOM_YAW, "isam2", {}, RUNS, "rms/crlb", 1.2),
    # long bins lose nothing with exact compensation
    ("carousel-lm-10s-exact", CAROUSEL, "lm", {"bin_s": 10.0, "compensation": "exact"}, RUNS, "rms/crlb", 1.2),
    ("carousel-isam2-10s-exact", CAROUSEL, "isam2", {"bin_s": 10.0, "compensation": "exact"}, RUNS, "rms/crlb", 1.2),
    ("random-yaw-lm-10s-exact", RANDOM_YAW, "lm", {"bin_s": 10.0, "compensation": "exact"}, RUNS, "rms/crlb", 1.2),
    # zeroth order at 10-s bins on a fast carousel shows the integration limit (heading frozen at the bin start)
    ("carousel-lm-10s-zeroth", CAROUSEL, "lm", {"bin_s": 10.0, "compensation": "zeroth"}, 10, "rms/crlb>=", 5.0),
    ("carousel-isam2-10s-zeroth", CAROUSEL, "isam2", {"bin_s": 10.0, "compensation": "zeroth"}, 10, "rms/crlb>=", 5.0),
    # a time-varying bias: smoothers and filters in the constant-bias rows' efficiency and NEES bands
    ("bias-instability-lm", BIAS_INSTABILITY, "lm", {}, RUNS, "rms/crlb", 1.2),
    ("bias-instability-isam2", BIAS_INSTABILITY, "isam2", {}, RUNS, "rms/crlb", 1.2),
    ("bias-instability-ekf", BIAS_INSTABILITY, "ekf", {}, RUNS, "rms/crlb", 1.2),
    ("bias-instability-ukf", BIAS_INSTABILITY, "ukf", {}, RUNS, "rms/crlb", 1.2),
    # analytic static alignment on a navigation-grade static record
    ("static-nav-coarse", STATIC_NAV, "coarse", {}, RUNS, "rms/static", 1.2),
    # declared expected failure: coarse under rotation
    ("carousel-coarse", CAROUSEL, "coarse", {}, 5, "xfail", "rotating"),
]
