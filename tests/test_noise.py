"""northbench noise: Allan-deviation fits against known simulated noise (interval coverage over seeds),
the noise-file schema (round trip, refusal of bad files), and the command line."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from northbench.compare import noise as nz
from northbench.scenarios import ScenarioSpec, generate, sensor_model
from northbench.scenarios import noisefile as nf
from northbench.scenarios.sensors import grade_names

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SEEDS = range(20)


def nb(*args):
    env = dict(os.environ, PYTHONPATH=ROOT, MPLBACKEND="Agg")
    return subprocess.run([sys.executable, "-m", "northbench", *args], capture_output=True, text=True, env=env, timeout=300)


def _coverage(spec_kw, truth, sensors, dur, rate, seeds=SEEDS):
    """Per (sensor, key): (intervals holding the truth, intervals stated, axis-runs, median relative half-width)
    of the 95 % intervals over seeds × axes. A term marked not identifiable states no interval."""
    out = {k: [0, 0, 0, []] for k in truth}
    for s in seeds:
        rec, _ = generate(ScenarioSpec(motion="static", duration_s=dur, rate_hz=rate, heading_deg=30.0, **spec_kw), s)
        d = nz.summary(nz.analyse(rec, "sim", sensors=sensors))
        for (sensor, key), tv in truth.items():
            ikey = "correlation_time_interval_s" if key == "correlation_time_s" else key + "_interval"
            for i in range(3):
                iv = d[sensor][ikey][i]
                out[(sensor, key)][2] += 1
                if iv is not None:
                    out[(sensor, key)][1] += 1
                    out[(sensor, key)][0] += iv[0] <= tv <= iv[1]
                    out[(sensor, key)][3].append((iv[1] - iv[0]) / 2 / d[sensor][key][i])
    return {k: (h, n, m, float(np.median(w)) if w else np.inf) for k, (h, n, m, w) in out.items()}


def _check(cov, identified=0.75):
    for k, (h, n, m, w) in cov.items():
        assert n >= identified * m, f"{k}: identified in {n} of {m} axis-runs"
        assert h >= 0.9 * n, f"{k}: {h}/{n} stated intervals hold the truth"


@pytest.mark.slow  # Monte Carlo coverage over seeds: the slow statistical step
def test_gauss_markov_bias_white_noise_intervals_cover_the_truth():
    """1 h at 10 Hz, gyro and accelerometer white noise + a Gauss–Markov bias (T = 60 s, 100 s)."""
    kw = dict(grade="stim300", gyro_arw_deg_rt_h=0.15, gyro_instability_deg_h=3.0, gyro_correlation_time_s=60.0,
              accel_vrw_m_s_rt_h=0.03, accel_instability_mg=0.05, accel_correlation_time_s=100.0)
    truth = {
        ("gyro", "arw"): 0.15,
        ("gyro", "bias_instability"): float(nf.instability_from_gm_sigma(3.0)),
        ("gyro", "correlation_time_s"): 60.0,
        ("accel", "arw"): 0.03,
        ("accel", "bias_instability"): float(nf.instability_from_gm_sigma(50.0)),
        ("accel", "correlation_time_s"): 100.0,
    }
    cov = _coverage(kw, truth, ("gyro", "accel"), 3600.0, 10.0)
    print(cov)
    _check(cov)
    # useful widths (median half-width / value): white noise ~1 %, bias instability ~±30-60 %, correlation time ~±70 %
    assert cov[("gyro", "arw")][3] < 0.03 and cov[("accel", "arw")][3] < 0.03
    assert cov[("gyro", "bias_instability")][3] < 0.5 and cov[("accel", "bias_instability")][3] < 0.75
    assert cov[("gyro", "correlation_time_s")][3] < 1.5


@pytest.mark.slow  # Monte Carlo coverage over seeds: the slow statistical step
def test_rate_random_walk_intervals_cover_the_truth():
    """4 h at 2 Hz, gyro white noise + rate random walk."""
    kw = dict(grade="stim300", gyro_arw_deg_rt_h=0.05, gyro_rrw_deg_h_rt_h=3.0)
    cov = _coverage(kw, {("gyro", "arw"): 0.05, ("gyro", "rate_random_walk"): 3.0}, ("gyro",), 4 * 3600.0, 2.0)
    print(cov)
    _check(cov)
    assert cov[("gyro", "rate_random_walk")][3] < 0.6


def test_short_log_marks_terms_not_identifiable():
    rec, _ = generate(ScenarioSpec(motion="static", duration_s=120.0, rate_hz=10.0, grade="tactical"), 1)
    d = nz.summary(nz.analyse(rec, "short"))
    assert all(v is not None for v in d["gyro"]["arw"])
    assert d["gyro"]["rate_random_walk"] == [None, None, None]
    assert d["gyro"]["correlation_time_s"] == [None, None, None]
    assert "not identifiable from this log" in d["gyro"]["notes"]


@pytest.mark.parametrize("grade", grade_names())
def test_noise_file_round_trip_of_every_grade(grade, tmp_path):
    m = sensor_model(grade)
    nf.write(tmp_path / "g.toml", nf.from_sensor_model(m))
    back = nf.load(tmp_path / "g.toml").sensor_model()
    for tri in ("gyro", "accel"):
        a, b = getattr(m, tri), getattr(back, tri)
        for k in ("bias_sigma", "noise_density", "instability", "correlation_time", "random_walk", "scale_factor", "present"):
            np.testing.assert_allclose(getattr(a, k), getattr(b, k), rtol=1e-10, atol=0, err_msg=f"{grade} {tri} {k}")


GOOD = """schema = 1
[gyro]
arw_deg_rt_h = [0.01, 0.01, 0.01]
bias_instability_deg_h = [0.0, 0.0, 0.0]
[accel]
vrw_m_s_rt_h = [0.03, 0.03, 0.03]
bias_instability_ug = [0.0, 0.0, 0.0]
"""

BAD = {
    "unknown key": (GOOD.replace("[accel]", "colour = [1, 2, 3]\n[accel]"), "gyro.colour: unknown key"),
    "wrong units": (GOOD.replace("arw_deg_rt_h", "arw_rad_rt_s"), "wrong units"),
    "negative": (GOOD.replace("arw_deg_rt_h = [0.01, 0.01, 0.01]", "arw_deg_rt_h = [0.01, -0.01, 0.01]"), "gyro.arw_deg_rt_h[y]"),
    "missing": (GOOD.replace("vrw_m_s_rt_h = [0.03, 0.03, 0.03]\n", ""), "accel.vrw_m_s_rt_h: missing"),
    "two values": (GOOD.replace("[0.03, 0.03, 0.03]", "[0.03, 0.03]"), "three numbers"),
    "unit in value": (GOOD.replace("[0.01, 0.01, 0.01]", '"0.01 deg/rt-h"'), "the unit is in the key name"),
    "corr time needed": (GOOD.replace("bias_instability_deg_h = [0.0, 0.0, 0.0]", "bias_instability_deg_h = [0.1, 0.1, 0.1]"), "correlation_time_s: missing"),
    "implausible": (GOOD.replace("[0.01, 0.01, 0.01]", "[500.0, 500.0, 500.0]"), "wrong units?"),
    "no schema": (GOOD.replace("schema = 1\n", ""), "schema: missing"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_noise_files_are_refused_with_one_line(case, tmp_path):
    text, expect = BAD[case]
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(nf.NoiseFileError) as e:
        nf.load(p)
    msg = str(e.value)
    assert "\n" not in msg and str(p) in msg and expect in msg, msg


def test_spec_noise_file_key_and_unchanged_content_keys(tmp_path):
    spec = ScenarioSpec()
    assert "noise_file" not in spec.to_dict()  # specs without it keep their content keys
    p = tmp_path / "n.toml"
    p.write_text(GOOD)
    s2 = ScenarioSpec.from_mapping({"noise_file": str(p), "motion": "static"})
    assert s2.to_dict()["noise_file"] == str(p)
    assert ScenarioSpec.from_mapping(s2.to_dict()) == s2
    m = s2.sensor_model()
    assert np.isclose(m.gyro.noise_density[0], nf.KEYS["gyro"]["arw_deg_rt_h"][4] * 0.01)


@pytest.fixture(scope="module")
def static_log(tmp_path_factory):
    d = tmp_path_factory.mktemp("noise")
    r = nb("simulate", "--motion", "static", "--grade", "stim300", "--latitude", "40", "--duration", "1800", "--rate-hz", "10",
           "--seed", "4", "-q", "-o", str(d / "static.csv"))
    assert r.returncode == 0, r.stderr
    return d / "static.csv"


def test_noise_cli_json_files_and_align_uses_the_file(static_log):
    d = static_log.parent
    r = nb("noise", str(static_log), "-o", str(d / "unit.toml"), "--json")
    assert r.returncode == 0, r.stderr
    o = json.loads(r.stdout)
    for tri in ("gyro", "accel"):
        for k in ("arw", "arw_interval", "bias_instability", "rate_random_walk", "notes"):
            assert k in o[tri]
        assert len(o[tri]["arw"]) == 3
    assert o["duration_s"] == pytest.approx(1800.0)
    assert abs(o["gyro"]["arw"][0] - 0.15) < 0.01
    for f in ("unit.toml", "unit.png", "unit.md"):
        assert (d / f).stat().st_size > 0
    r = nb("align", str(static_log), "--latitude", "40", "--noise", str(d / "unit.toml"), "--estimator", "coarse", "--json")
    assert r.returncode == 0, r.stderr
    nm = json.loads(r.stdout)["noise_model"]
    assert nm["from"] == f"noise file {d / 'unit.toml'}" and "Allan deviation" in nm["source"]


def test_noise_cli_refuses_moving_and_short_logs(tmp_path):
    r = nb("simulate", "--motion", "carousel", "--grade", "tactical", "--latitude", "40", "--duration", "600", "--rate-hz", "10",
           "-q", "-o", str(tmp_path / "car.csv"))
    assert r.returncode == 0, r.stderr
    r = nb("noise", str(tmp_path / "car.csv"))
    assert r.returncode == 2 and "not static" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    r = nb("simulate", "--motion", "maytag", "--grade", "tactical", "--latitude", "40", "--duration", "600", "--rate-hz", "10",
           "-q", "-o", str(tmp_path / "may.csv"))
    r = nb("noise", str(tmp_path / "may.csv"))
    assert r.returncode == 2 and "not static" in r.stderr and "t = " in r.stderr and len(r.stderr.strip().splitlines()) == 1
    r = nb("simulate", "--motion", "static", "--grade", "tactical", "--latitude", "40", "--duration", "2", "--rate-hz", "10",
           "-q", "-o", str(tmp_path / "short.csv"))
    r = nb("noise", str(tmp_path / "short.csv"))
    assert r.returncode == 2 and "too short" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_align_refuses_a_bad_noise_file(static_log, tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text(BAD["negative"][0])
    r = nb("align", str(static_log), "--latitude", "40", "--noise", str(p))
    assert r.returncode == 2 and str(p) in r.stderr and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
