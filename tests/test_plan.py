"""northbench plan: the bound's heading σ against alignment time per motion — the JSON interface, bad
input, and (slow) agreement with the lm Monte Carlo RMS; the noise → align --noise round trip (slow)."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from scipy import stats

from northbench.compare import noise as nz
from northbench.compare import plan as pl
from northbench.scenarios import ScenarioSpec, generate, sensor_model
from northbench.scenarios import noisefile as nf

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def nb(*args):
    env = dict(os.environ, PYTHONPATH=ROOT, MPLBACKEND="Agg")
    return subprocess.run([sys.executable, "-m", "northbench", *args], capture_output=True, text=True, env=env, timeout=300)


def test_six_motions_over_ten_minutes():
    # its time (target ≤ 2 s) is a benchmark: python benchmarks/run.py --only plan
    plans = pl.plan(sensor_model("tactical"), 40.0, pl.DEFAULT_MOTIONS, duration_s=600.0)
    assert [p.name for p in plans] == list(pl.DEFAULT_MOTIONS)
    for p in plans:
        fin = np.isfinite(p.sigma_deg)
        assert np.all(np.diff(p.sigma_deg[fin]) <= 1e-9)  # more data never loosens the bound


def test_time_to_target_is_where_the_curve_crosses_it():
    plans = pl.plan(sensor_model("tactical"), 40.0, ("carousel", "static"), duration_s=600.0, target_deg=0.2)
    car, st = plans
    assert car.time_to_target_s is not None and st.time_to_target_s is None  # static: the 1 deg/h bias stays
    assert np.interp(car.time_to_target_s, car.time_s, car.sigma_deg) == pytest.approx(0.2, rel=0.05)
    assert pl.fastest(plans).name == "carousel"


def test_plan_cli_json_and_figure(tmp_path):
    r = nb("plan", "--grade", "fog", "--latitude", "45", "--motion", "static,carousel,maytag", "--duration", "300",
           "--json", "--figure", str(tmp_path / "p.png"))
    assert r.returncode == 0, r.stderr
    o = json.loads(r.stdout)
    assert o["latitude_deg"] == 45.0 and set(o["motions"]) == {"static", "carousel", "maytag"}
    for m in o["motions"].values():
        assert len(m["time_s"]) == len(m["sigma_deg"]) == len(m["initial_sigma_deg"]) > 10
        assert "time_to_target_s" in m
    assert (tmp_path / "p.png").stat().st_size > 0


def test_plan_takes_a_noise_file_and_refuses_bad_input(tmp_path):
    p = tmp_path / "fog.toml"
    nf.write(p, nf.from_sensor_model(sensor_model("fog")))
    r = nb("plan", "--noise", str(p), "--latitude", "45", "--motion", "carousel", "--json")
    assert r.returncode == 0, r.stderr
    g = nb("plan", "--grade", "fog", "--latitude", "45", "--motion", "carousel", "--json")
    a, b = json.loads(r.stdout)["motions"]["carousel"], json.loads(g.stdout)["motions"]["carousel"]
    np.testing.assert_allclose(a["sigma_deg"], b["sigma_deg"], rtol=1e-9)
    p.write_text(p.read_text().replace("arw_deg_rt_h", "arw_per_hour"))
    for args in (("--noise", str(p)), ("--grade", "nonsense"), ("--grade", "fog", "--motion", "wobble")):
        r = nb("plan", *args, "--latitude", "45")
        assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr, r.stderr


def _rms_interval(err, level=0.95):
    n = err.size
    rms = float(np.sqrt(np.mean(err**2)))
    return rms * np.sqrt(n / stats.chi2.ppf(0.5 + level / 2, n)), rms * np.sqrt(n / stats.chi2.ppf(0.5 - level / 2, n))


@pytest.mark.slow
@pytest.mark.parametrize("motion", ["static", "carousel", "random-yaw"])
def test_plan_matches_lm_monte_carlo_rms(motion):
    """σ of the final heading at 2, 5 and 10 min inside the 95 % sampling interval of lm's RMS over 50 runs (fog, 40°)."""
    from northbench.estimators import registry

    sensor = sensor_model("fog")
    times = np.array([120.0, 300.0, 600.0])
    p = pl.plan(sensor, 40.0, (motion,), duration_s=600.0)[0]
    bound = np.interp(times, p.time_s, p.sigma_deg)
    spec = ScenarioSpec(motion=motion, grade="fog", latitude_deg=40.0, duration_s=600.0, rate_hz=20.0)
    est = registry.make("lm")
    errs = []
    for seed in range(50):
        rec, truth = generate(spec, seed)
        e = est.align(rec, spec.latitude, spec.sensor_model(), times)
        yaw_true = np.interp(times, truth.time, np.unwrap(truth.yaw))
        errs.append(np.degrees(np.angle(np.exp(1j * (np.asarray(e.heading) - yaw_true)))))
    errs = np.array(errs)
    for k, t in enumerate(times):
        lo, hi = _rms_interval(errs[:, k])
        print(motion, t, bound[k], lo, hi)
        assert lo <= bound[k] <= hi, f"{motion} at {t:g} s: bound {bound[k]:.4g} deg outside the RMS interval [{lo:.4g}, {hi:.4g}]"


@pytest.mark.slow
def test_noise_file_round_trip_through_align(tmp_path):
    """noise on a simulated static log → noise file → align with it: NEES over seeds inside its χ² band,
    as with the true noise parameters."""
    from northbench.estimators import registry

    kw = dict(grade="stim300", gyro_arw_deg_rt_h=0.05, gyro_instability_deg_h=0.5, gyro_correlation_time_s=60.0,
              gyro_bias_sigma_deg_h=0.5)
    rec, _ = generate(ScenarioSpec(motion="static", duration_s=3600.0, rate_hz=10.0, **kw), 999)
    model = nz.to_noise_model(nz.analyse(rec, "static"))
    # the turn-on bias cannot come from one static log: take the datasheet's, as a user would
    g = dict(model.gyro, turn_on_bias_deg_h=(0.5, 0.5, 0.5))
    fitted = nf.NoiseModel(g, model.accel, name="fitted").sensor_model()
    spec = ScenarioSpec(motion="carousel", duration_s=300.0, rate_hz=50.0, latitude_deg=40.0, **kw)
    est = registry.make("isam2")
    runs = 30
    nees = {"fitted": [], "true": []}
    for seed in range(runs):
        r, truth = generate(spec, seed)
        for name, sensor in (("fitted", fitted), ("true", spec.sensor_model())):
            e = est.align(r, spec.latitude, sensor).last()
            err = np.angle(np.exp(1j * (e["initial_heading"] - truth.heading0)))
            nees[name].append((err / e["initial_heading_sigma"]) ** 2)
    lo, hi = stats.chi2.ppf([0.025, 0.975], runs) / runs
    for name, v in nees.items():
        print(name, np.mean(v), lo, hi)
        assert lo <= np.mean(v) <= hi, f"{name}: NEES {np.mean(v):.3g} outside [{lo:.3g}, {hi:.3g}]"
