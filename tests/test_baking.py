"""The baking report's own arithmetic (paired baking index, recovery time) and its spec: every line's labels
and reference exist in the campaign, and the renderer names no estimator."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from northbench.compare.report import load_spec
from northbench.compare.reports_lib import baking, baking_index

ROOT = Path(__file__).resolve().parent.parent


def test_paired_ratio_is_the_rms_ratio_with_an_interval_that_covers_it():
    rng = np.random.default_rng(1)
    b = rng.standard_normal(200)
    a = 3.0 * b + 0.1 * rng.standard_normal(200)  # strongly paired: the interval is tight
    r, lo, hi = baking_index.paired_ratio(a, b)
    assert r == pytest.approx(np.sqrt(np.mean(a**2) / np.mean(b**2)))
    assert lo < r < hi and hi - lo < 0.1
    # unpaired noise of the same size: a wide interval around 1
    r2, lo2, hi2 = baking_index.paired_ratio(rng.standard_normal(200), b)
    assert lo2 < 1.0 < hi2 and hi2 - lo2 > 0.15
    # NaN pairs are dropped, one run has no interval
    r3, lo3, hi3 = baking_index.paired_ratio([2.0, np.nan], [1.0, 5.0])
    assert r3 == pytest.approx(2.0) and np.isnan(lo3) and np.isnan(hi3)


def test_recovery_time_is_the_first_time_it_stays_within_the_factor():
    t = [15.0, 30.0, 60.0, 120.0, 600.0]
    s = pd.DataFrame({"estimator": ["x"] * 5 + ["ref"] * 5, "t_s": t * 2, "rms_initial_deg": [10, 1.5, 5, 1.5, 1.2] + [1.0] * 5})
    assert baking_index.recovery_time(s, "x", "ref") == 120.0  # 30 s is within 2× but it leaves again at 60 s
    s.loc[4, "rms_initial_deg"] = 3.0
    assert np.isnan(baking_index.recovery_time(s, "x", "ref"))


def test_baking_table_pairs_runs_by_seed():
    rows = []
    for i in range(40):
        for lab, err in (("f ref", 0.1 * (i % 5 - 2)), ("f e=90", 0.3 * (i % 5 - 2)), ("sm", 0.1 * (i % 5 - 2))):
            rows.append({"estimator": lab, "t_s": 600.0, "seed_index": i, "initial_heading_err_deg": err, "converged_initial": True, "nees_initial": 1.0, "aid_sigma_deg": 90.0, "crlb_initial_heading_deg": 0.15})
    df = pd.DataFrame(rows)
    lines = [{"prefix": "f", "legend": "f", "group": "disease", "reference": "f ref", "labels": {90.0: "f e=90"}}]
    tab = baking_index.baking_table(df, lines, ["sm"], "f ref", 600.0)
    f = tab[tab["line"] == "f"].iloc[0]
    assert f["baking_index"] == pytest.approx(3.0) and f["baking_lo"] == pytest.approx(3.0) and f["runs"] == 40
    assert tab[tab["line"] == "sm"].iloc[0]["baking_index"] == pytest.approx(1.0)
    assert f["linear_prior_index"] == pytest.approx(1.0, abs=0.01)  # an honest 90° prior pulls nothing


def test_linear_prior_index_is_the_gaussian_pull():
    # σ = 0.2°, CRLB 0.15°: I_p/(I_p + I_d) = 25/(25 + 44.4) of a 1° offset stays
    idx, pull = baking_index.linear_prior_index(1.0, 0.2, 0.15, 0.15)
    assert pull == pytest.approx(25.0 / (25.0 + 1 / 0.15**2))
    assert idx == pytest.approx(np.hypot(pull, 0.15) / 0.15)


def test_spec_lines_match_the_campaign():
    spec = load_spec("baking")
    labels = {e.label for e in spec.campaign("aiding").estimators}
    errors = spec.options["errors_deg"]
    for ln in spec.options["lines"]:
        assert ln["reference"] in labels, ln
        for e in errors:
            assert f"{ln['prefix']} e={baking.fmt_e(e)}" in labels, (ln["prefix"], e)
    # the references are honest small starts of a single linearisation; the disease lines are one linearisation
    by = {e.label: e for e in spec.campaign("aiding").estimators}
    for ln in spec.options["lines"]:
        ref = by[ln["reference"]]
        assert ref.aid.error_deg <= 1.0 and ref.aid.honest and ref.params.get("heading_hypotheses") == 1
        if ln["group"] == "disease":
            assert by[f"{ln['prefix']} e=180"].params["heading_hypotheses"] == 1
    # every size keeps the bank's label the report tests read
    assert "ekf e=180" in {e.label for e in spec.campaign("aiding", "test").estimators}


def test_renderer_names_no_estimator():
    files = sorted((ROOT / "compare" / "reports_lib").glob("baking*.py"))  # the renderer, its arithmetic and its prose
    assert len(files) == 3
    for p in files:
        assert not re.search(r'"(lm|isam2|ekf|ukf|coarse|ekf-rts|iekf)"', p.read_text()), p.name
