"""The judge: truth firewall, honest aiding, honest metrics, code-fingerprinted results, declarations."""

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from northbench.compare import fingerprint
from northbench.compare.aiding import Aid, aid_draws, aided_bound
from northbench.compare.campaign import Campaign
from northbench.compare.execute import execute_unit
from northbench.compare.metrics import efficiency, efficiency_ci, judged_failure, rms_bound
from northbench.estimators import registry
from northbench.estimators.base import Estimator
from northbench.scenarios import ScenarioSpec, generate

ROOT = Path(__file__).resolve().parent.parent


# --- truth firewall ------------------------------------------------------------------------------
def test_fixed_and_random_bias_specs_hand_the_estimator_the_same_sensor_model():
    base = dict(motion="static", grade="tactical", duration_s=20.0)
    fixed = ScenarioSpec(**base, gyro_bias_deg_h=[0.7, -0.3, 0.2], accel_bias_mg=[0.1, 0.0, -0.2], gyro_scale_ppm=[50, 0, 0])
    random = ScenarioSpec(**base)
    assert fixed.sensor_model().gyro.bias is not None  # the spec fixes a realised value ...
    assert fixed.sensor_model().prior() == random.sensor_model().prior()  # ... the estimator never sees it

    seen = []

    class Spy(Estimator):
        name = "spy"
        version = "0"
        summary = "records the sensor model it is given"

        def _align(self, problem):
            seen.append(problem.sensor)
            raise RuntimeError("stop")

    for spec in (fixed, random):
        rec, tr = generate(spec, 3)
        with pytest.raises(RuntimeError):
            Spy().align(rec, tr.latitude, tr.sensor)  # even handed the truth's own model
    assert seen[0] == seen[1] and seen[0].gyro.bias is None and seen[0].gyro.scale_factor == (0.0, 0.0, 0.0)


# --- honest aiding ----------------------------------------------------------------------------
def test_aid_draws_have_the_declared_sigma():
    n = 4000
    draws = [aid_draws(7, 12345, i) for i in range(n)]
    for dist, sd in (("normal", 10.0), ("uniform", 10.0 / np.sqrt(3.0)), ("fixed", 10.0)):
        a = Aid(10.0, dist)
        off = np.array([a.offset_deg(d) for d in draws])
        assert a.sigma_deg == pytest.approx(sd) and a.draw_sigma_deg == pytest.approx(sd)
        # the sample σ of n draws lies within 5 standard errors of the declared σ (normal: σ/√(2n))
        assert abs(np.std(off) - sd) < 5 * sd / np.sqrt(2 * n), dist
    assert set(np.abs([Aid(3.0, "fixed").offset_deg(d) for d in draws[:50]])) == {3.0}
    over = Aid(10.0, "fixed", declared_sigma_deg=1.0)
    assert over.sigma_deg == 1.0 and over.draw_sigma_deg == 10.0 and not over.honest


def test_aided_rows_carry_the_aid_and_the_bound_for_the_draw_actually_given(tmp_path):
    d = {
        "campaign": {"name": "aid", "runs": 1, "seed": 3, "eval_times_s": [30]},
        "scenario": {"motion": "carousel", "duration_s": 30, "grade": "tactical"},
        "estimator": [
            {"name": "ekf", "label": "u", "initial_heading_error_deg": 6, "aid_distribution": "uniform"},
            {"name": "ekf", "label": "o", "initial_heading_error_deg": 6, "aid_distribution": "fixed", "aid_sigma_deg": 1},
        ],
    }
    camp = Campaign.from_mapping(d)
    rows = {c["estimator"][0]: c for _, c, _ in execute_unit(next(camp.units()))}
    u, o = rows["u"], rows["o"]
    assert u["aid_sigma_deg"][0] == pytest.approx(6 / np.sqrt(3)) and u["aid_draw_sigma_deg"][0] == pytest.approx(6 / np.sqrt(3))
    assert o["aid_sigma_deg"][0] == 1.0 and o["aid_draw_sigma_deg"][0] == 6.0
    c0 = u["crlb_initial_heading_deg"][0]
    assert u["crlb_initial_heading_aided_deg"][0] == pytest.approx(float(aided_bound(c0, 6 / np.sqrt(3))))
    assert o["crlb_initial_heading_aided_deg"][0] == pytest.approx(float(aided_bound(c0, 6.0)))  # the draw's σ, not the declared one
    assert abs(abs(o["aid_heading_deg"][0] - o["initial_heading_true_deg"][0]) % 360 - 6.0) < 1e-9
    assert u["bound_kind"][0] == "aided" and u["bound_initial_deg"][0] == u["crlb_initial_heading_aided_deg"][0]


def test_a_static_assuming_estimator_is_judged_against_the_known_rotation_bound():
    d = {
        "campaign": {"name": "st", "runs": 1, "seed": 3},
        "scenario": {"motion": "static", "duration_s": 60, "grade": "navigation"},
        "estimator": [{"name": n} for n in registry.BUILTINS if "static" in registry.load(n).assumes][:1] + [{"name": registry.DEFAULT}],
    }
    rows = [c for _, c, _ in execute_unit(next(Campaign.from_mapping(d).units()))]
    st, other = rows
    assert st["bound_kind"][0] == "known-rotation" and other["bound_kind"][0] == "unaided"
    assert st["bound_initial_deg"][0] == st["crlb_initial_heading_known_rotation_deg"][0] < st["crlb_initial_heading_deg"][0]


# --- honest metrics ---------------------------------------------------------------------------
def test_efficiency_uses_the_rms_of_the_per_run_bounds():
    # runs at exactly their own bound b_i: the RMS error is √(mean b²), so the efficiency is 1 exactly
    b = np.array([0.1, 0.1, 0.4, 0.4])
    err = b * np.array([1, -1, 1, -1])
    assert efficiency(rms_bound(b), float(np.sqrt(np.mean(err**2)))) == pytest.approx(1.0)
    assert float(np.mean(b)) / float(np.sqrt(np.mean(err**2))) == pytest.approx(0.8575, abs=1e-3)  # the mean bound: 14% "inefficient"
    lo, hi = efficiency_ci(err, b, n_boot=200)
    assert lo <= 1.0 <= hi


def test_gross_error_is_judged_against_the_bound():
    f = judged_failure([0.1, 6.0, np.nan, 1.0], [1.0, 1.0, 1.0, np.inf], [0.1, 0.1, 0.1, 0.1], [1.0, 1.0, 1.0, 1.0])
    assert f.tolist() == [False, True, True, False]


# --- declarations -----------------------------------------------------------------------------
def test_compare_knows_no_estimator_by_name():
    pat = re.compile(r'"(' + "|".join(re.escape(n) for n in registry.BUILTINS) + r')"')
    hits = [f"{p.relative_to(ROOT)}:{i}" for p in (ROOT / "compare").rglob("*.py") for i, line in enumerate(p.read_text().splitlines(), 1) if pat.search(line)]
    assert not hits, hits


def test_campaign_checks_hyper_parameters_against_the_declared_constraints():
    from northbench.compare.campaign import CampaignError

    d = {"campaign": {"name": "c"}, "scenario": {"duration_s": 20}, "estimator": [{"name": registry.DEFAULT, "params": {"bin_s": 100.0}}]}
    with pytest.raises(CampaignError, match=r"params\.bin_s: expected a number in \[0\.01, 60\] s"):
        Campaign.from_mapping(d)


# --- provenance: the source fingerprints -------------------------------------------------------------
def test_fingerprint_ignores_docstrings_and_comments_but_not_constants(tmp_path, monkeypatch):
    pkg = tmp_path / "fpkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    src = '"""Doc."""\nK = 5.0  # a constant\n\ndef f(x):\n    """Doc."""\n    return K * x\n'
    (pkg / "m.py").write_text(src)
    monkeypatch.syspath_prepend(str(tmp_path))
    fp = lambda: (fingerprint.clear_cache(), fingerprint.fingerprint(("fpkg.m",), ("fpkg",)))[1]  # noqa: E731
    a = fp()
    (pkg / "m.py").write_text(src.replace('"""Doc."""', '"""Other words."""').replace("# a constant", "# reworded"))
    assert fp() == a
    (pkg / "m.py").write_text(src.replace("K = 5.0", "K = 5.5"))
    assert fp() != a
    (pkg / "m.py").write_text(src)
    assert fp() == a
    fingerprint.clear_cache()


def _copy_project(dst: Path):
    for d in ("northbench", "scenarios", "estimators", "compare"):
        shutil.copytree(ROOT / d, dst / d, ignore=shutil.ignore_patterns("__pycache__"))


def _run(cwd: Path, toml: Path, results: Path) -> tuple[int, int, int]:
    env = {**os.environ, "PYTHONPATH": str(cwd)}
    r = subprocess.run([sys.executable, "-m", "northbench", "run", str(toml), "--executor", "serial", "--results", str(results)], cwd=cwd, env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    m = re.search(r"(\d+) computed, (\d+) already stored \((\d+) of the computed replace rows of an earlier declared version\)", r.stdout)
    assert m, r.stdout
    return int(m.group(1)), int(m.group(2)), int(m.group(3))


@pytest.mark.parametrize(
    "path, old, new",
    [("scenarios/generator.py", 'VERSION = "1"', 'VERSION = "2"'), pytest.param("compare/execute.py", 'VERSION = "1"', 'VERSION = "2"', marks=pytest.mark.slow)],
    ids=["generator", "rows"],
)
def test_editing_code_recomputes_nothing_bumping_a_layer_recomputes_and_reverting_serves_the_stored_rows(tmp_path, path, old, new):
    proj = tmp_path / "proj"
    _copy_project(proj)
    toml = tmp_path / "t.toml"
    toml.write_text('[campaign]\nname = "fp"\nruns = 2\nseed = 1\n[scenario]\nmotion = "static"\nduration_s = 20\n[[estimator]]\nname = "coarse"\n')
    res = tmp_path / "results"
    check = subprocess.run([sys.executable, "-c", "import northbench.scenarios, northbench.compare; print(northbench.scenarios.__file__)"], cwd=proj, env={**os.environ, "PYTHONPATH": str(proj)}, capture_output=True, text=True)
    assert check.stdout.strip().startswith(str(proj)), check.stdout  # the copy is what runs
    assert _run(proj, toml, res) == (2, 0, 0)
    f = proj / path
    text = f.read_text()
    f.write_text(text + "\n\ndef unused_helper():\n    return 0\n")  # code that moves nothing re-keys nothing
    assert _run(proj, toml, res) == (0, 2, 0)
    assert old in text
    f.write_text(text.replace(old, new))
    assert _run(proj, toml, res) == (2, 0, 2)  # a bumped layer: its rows are recomputed, and said so
    f.write_text(text)
    assert _run(proj, toml, res) == (0, 2, 0)  # reverted: the stored rows are served again


# --- sigma that covers the error ---------------------------------------------------------------
def test_zeroth_order_closed_form_matches_the_steady_turn():
    from northbench.estimators.preintegration import zeroth_order_heading_error

    rec, tr = generate(ScenarioSpec(motion="carousel", yaw_rate_deg_s=6.0, duration_s=60.0), 1)
    err, rate = zeroth_order_heading_error(rec, 1.0, tr.latitude)
    assert np.degrees(rate) == pytest.approx(6.0, rel=1e-3) and np.degrees(err) == pytest.approx(3.0, rel=1e-3)


def test_align_refuses_zeroth_order_where_its_integration_term_dominates(tmp_path):
    log = tmp_path / "car.csv"
    nb = [sys.executable, "-m", "northbench"]
    r = subprocess.run(nb + ["simulate", "--motion", "carousel", "--yaw-rate", "6", "--grade", "tactical", "--latitude", "40", "--heading", "10", "--duration", "300", "--seed", "2", "-o", str(log), "-q"], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    for est in ("isam2", "lm", "ekf"):
        r = subprocess.run(nb + ["align", str(log), "--latitude", "40", "--grade", "tactical", "--compensation", "zeroth", "--estimator", est], cwd=ROOT, capture_output=True, text=True)
        assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
        line = r.stderr.strip()
        assert "\n" not in line and "1-s bins" in line and "turning at 6 deg/s" in line and "--compensation exact" in line, line
    # a slow turn: the term is small, it goes into the sigma, and the sigma covers the error
    slow = tmp_path / "slow.csv"
    subprocess.run(nb + ["simulate", "--motion", "carousel", "--yaw-rate", "0.05", "--grade", "tactical", "--latitude", "40", "--heading", "10", "--duration", "300", "--seed", "2", "-o", str(slow), "-q"], cwd=ROOT, check=True)
    r = subprocess.run(nb + ["align", str(slow), "--latitude", "40", "--grade", "tactical", "--compensation", "zeroth", "--estimator", "ekf", "--json"], cwd=ROOT, capture_output=True, text=True)
    out = json.loads(r.stdout)
    assert r.returncode == 0 and out["model_error_deg"] > 0
    assert abs(out["initial_heading_deg"] - 10.0) <= 3 * out["initial_heading_sigma_deg"]
