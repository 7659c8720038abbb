"""The scenario matrix as data: scenario × estimator × expected bound, or a declared expected failure.

Adding a scenario or an estimator adds rows here, not test functions (tests/test_matrix.py).
Each row: an id, scenario keys (scenarios.ScenarioSpec), the estimator and its hyper-parameters, the
number of runs (uniformly random true heading unless the scenario fixes it), the metric and its limit.

Metrics (initial heading at the last sample, over the runs):
- "rms/crlb"          RMS error / mean Cramér–Rao bound ≤ limit
- "rms/static"        RMS error / analytic static error sqrt(σ_b² + N²/T)/Ω_h (two gyros) ≤ limit
- "rms/crlb>="        RMS error / mean bound ≥ limit (a loss that must show, e.g. the integration limit)
"""

TACTICAL = {"grade": "tactical", "latitude_deg": 40.0, "duration_s": 600.0, "rate_hz": 100.0}
CAROUSEL = {**TACTICAL, "motion": "carousel", "yaw_rate_deg_s": 6.0}
RANDOM_YAW = {**TACTICAL, "motion": "random-yaw", "bandwidth": 5.0}
STATIC_NAV = {"motion": "static", "grade": "navigation", "latitude_deg": 40.0, "duration_s": 600.0, "rate_hz": 100.0}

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
    # analytic static alignment on a navigation-grade static record
    ("static-nav-coarse", STATIC_NAV, "coarse", {}, RUNS, "rms/static", 2.0),
    # declared expected failure: coarse under rotation
    ("carousel-coarse", CAROUSEL, "coarse", {}, 5, "xfail", "rotating"),
]
