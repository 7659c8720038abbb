"""The command line on logs written carelessly: a wrong time unit, days of data, increments read as
rates, a frame whose gravity contradicts it — refused at once with the fix named — and unusual but
valid logs (steeply rolled, 1 Hz, vibrating) aligned, not refused."""

import json
import os
import subprocess

import numpy as np
import pandas as pd
import pytest

from .cli_helpers import NB, ROOT, nb


# ------------------------------------------------------------------------ logs written carelessly


@pytest.fixture(scope="module")
def static_log(tmp_path_factory):
    d = tmp_path_factory.mktemp("careless")
    r = nb("simulate", "--motion", "static", "--grade", "tactical", "--latitude", "40", "--duration", "300",
           "--rate-hz", "100", "--seed", "1", "-q", "-o", str(d / "st.csv"))
    assert r.returncode == 0, r.stderr
    return d / "st.csv"


@pytest.fixture(scope="module")
def startup():
    """Wall time of a CLI run that refuses at once (interpreter and imports): the baseline."""
    t0 = __import__("time").monotonic()
    nb("align", "nothere.csv", "--latitude", "40")
    return __import__("time").monotonic() - t0


def _careless(static_log, d, kind):
    g = pd.read_csv(static_log)
    x = g.copy()
    if kind in ("ms", "us", "ns"):
        x["time"] = (g["time"] * {"ms": 1e3, "us": 1e6, "ns": 1e9}[kind]).round().astype("int64")
    elif kind == "rfu":  # an RFU log: x right, y forward, z up
        x["gyro_x"], x["gyro_y"], x["gyro_z"] = g["gyro_y"], g["gyro_x"], -g["gyro_z"]
        x["accel_x"], x["accel_y"], x["accel_z"] = g["accel_y"], g["accel_x"], -g["accel_z"]
    elif kind == "flu":
        x[["gyro_y", "gyro_z", "accel_y", "accel_z"]] *= -1
    elif kind == "sideways":  # x and z swapped: the x axis points down
        x[["accel_x", "accel_z"]] = g[["accel_z", "accel_x"]].to_numpy()
        x[["gyro_x", "gyro_z"]] = g[["gyro_z", "gyro_x"]].to_numpy()
    elif kind == "increments":  # delta-angles / delta-velocities over 0.01 s
        x.iloc[:, 1:] = g.iloc[:, 1:].to_numpy() * 0.01
    elif kind == "days":  # three days at 1 Hz
        t = np.arange(0.0, 3 * 86400 + 1)
        rng = np.random.default_rng(0)
        w = np.array([5.6e-5, 0.0, -4.7e-5]) + rng.normal(0, 1e-6, (t.size, 3))
        f = np.array([0.0, 0.0, -9.8]) + rng.normal(0, 1e-3, (t.size, 3))
        x = pd.DataFrame({"time": t, **{f"gyro_{a}": w[:, i] for i, a in enumerate("xyz")},
                          **{f"accel_{a}": f[:, i] for i, a in enumerate("xyz")}})
    p = d / f"{kind}.csv"
    x.to_csv(p, index=False)
    return p


CARELESS = [
    # kind, extra args, what the one line must say
    ("ms", [], ["column 'time'", "--time-units ms (100 Hz, 300 s)"]),
    ("us", [], ["column 'time'", "--time-units us (100 Hz, 300 s)"]),
    ("ns", [], ["column 'time'", "--time-units ns (100 Hz, 300 s)"]),
    ("rfu", [], ["accel_z", "the data look like RFU or FLU", "--frame RFU"]),
    ("flu", [], ["the data look like RFU or FLU", "--frame FLU"]),
    ("increments", [], ["0.098", "look like delta-velocities", "pass --increments"]),
    ("st", ["--increments"], ["980.3", "not increments: drop --increments"]),
    ("days", [], ["3 days", "--allow-long", "--time-units ms (1000 Hz"]),
]


@pytest.mark.parametrize("kind,extra,says", CARELESS, ids=[c[0] + "".join(c[1]) for c in CARELESS])
def test_careless_log_refused_at_once(static_log, tmp_path, startup, kind, extra, says):
    import time

    p = static_log if kind == "st" else _careless(static_log, tmp_path, kind)
    before = sorted(os.listdir(tmp_path))
    t0 = time.monotonic()
    r = nb("align", str(p), "--latitude", "40", "--json", *extra)
    took = time.monotonic() - t0
    assert r.returncode == 2, (r.returncode, r.stderr)
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert lines[0].startswith(f"northbench: error: {p}: ")
    for s in says:
        assert s in lines[0], (s, lines[0])
    o = json.loads(r.stdout)  # --json: one object with the same error
    assert list(o) == ["error"] and o["error"] == lines[0][len("northbench: error: "):]
    assert took < startup + 2.0, (took, startup)
    assert sorted(os.listdir(tmp_path)) == before


@pytest.mark.parametrize(
    "kind,extra,says",
    [
        # a frame stated explicitly is the user's word (a unit mounted upside down): warned, with the fix
        ("st", ["--frame", "RFU"], ["frame RFU", "a unit mounted upside down?", "the data look like FRD: pass --frame FRD"]),
        # a vertical x or y axis fits no supported frame, but a unit on its side is a real mounting
        ("sideways", [], ["accel_x", "steeply tilted", "reorder them so that z is vertical"]),
    ],
    ids=["st--frameRFU", "sideways"],
)
def test_careless_frame_warned_at_once(static_log, tmp_path, startup, kind, extra, says):
    import time

    p = static_log if kind == "st" else _careless(static_log, tmp_path, kind)
    env = dict(os.environ, PYTHONPATH=ROOT, MPLBACKEND="Agg")
    t0 = time.monotonic()
    proc = subprocess.Popen(NB + ["align", str(p), "--latitude", "40", "--json", "--estimator", "coarse", *extra], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    first = proc.stderr.readline()
    took = time.monotonic() - t0
    out, _ = proc.communicate(timeout=300)
    assert first.startswith(f"northbench: warning: {p}: "), first
    for s in says:
        assert s in first, (s, first)
    assert took < startup + 2.0
    assert proc.returncode == 0 and "heading_deg" in json.loads(out)


def _simulate_spec(tmp_path, name: str, spec_text: str, seed: int):
    """A log simulated from a scenario spec written as TOML text: its path."""
    spec = tmp_path / f"{name}.toml"
    spec.write_text(spec_text)
    p = tmp_path / f"{name}.csv"
    assert nb("simulate", "--spec", str(spec), "--seed", str(seed), "-q", "-o", str(p)).returncode == 0
    return p


def test_a_steeply_rolled_unit_is_aligned_not_refused(tmp_path):
    """The generator's own legitimate FRD log, rolled 80°: warned, aligned, and right."""
    p = _simulate_spec(tmp_path, "roll", 'motion = "carousel"\nroll_deg = 80.0\nduration_s = 300\ngrade = "tactical"\nheading_deg = 25.0\n', seed=3)
    r = nb("align", str(p), "--latitude", "40", "--grade", "tactical", "--json")
    assert r.returncode == 0 and "steeply tilted" in r.stderr, r.stderr
    o = json.loads(r.stdout)
    err = (o["initial_heading_deg"] - 25.0 + 180.0) % 360.0 - 180.0
    assert abs(err) <= 5 * o["initial_heading_sigma_deg"], (err, o["initial_heading_sigma_deg"])


@pytest.mark.parametrize("kind,flag", [("ms", ["--time-units", "ms"]), ("increments", ["--increments"]), ("days", ["--allow-long"])])
def test_the_named_fix_works(static_log, tmp_path, kind, flag):
    p = _careless(static_log, tmp_path, kind)
    r = nb("align", str(p), "--latitude", "40", "--json", "--estimator", "coarse", *flag)
    assert r.returncode == 0, r.stderr
    o = json.loads(r.stdout)
    assert o["time_s"] == pytest.approx(3 * 86400 if kind == "days" else 300.0)
    if kind == "ms":  # the same heading as the log in seconds
        ref = json.loads(nb("align", str(static_log), "--latitude", "40", "--json", "--estimator", "coarse").stdout)
        assert o["initial_heading_deg"] == pytest.approx(ref["initial_heading_deg"], abs=1e-6)


def test_one_hertz_log_warned_within_2_s_and_aligned(tmp_path, startup):
    import time

    p = tmp_path / "slow.csv"
    r = nb("simulate", "--motion", "static", "--grade", "tactical", "--latitude", "40", "--duration", "600",
           "--rate-hz", "1", "--seed", "1", "-q", "-o", str(p))
    assert r.returncode == 0, r.stderr
    env = dict(os.environ, PYTHONPATH=ROOT, MPLBACKEND="Agg")
    t0 = time.monotonic()
    proc = subprocess.Popen(NB + ["align", str(p), "--latitude", "40", "--json"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)
    first = proc.stderr.readline()
    took = time.monotonic() - t0
    out, rest = proc.communicate(timeout=300)
    assert first.startswith(f"northbench: warning: {p}: column 'time': sample rate 1 Hz is unusually low"), first
    assert took < startup + 2.0
    assert proc.returncode == 0 and not rest.strip()
    assert json.loads(out)["time_s"] == pytest.approx(600.0)


def test_earth_rate_floor_with_a_grade(static_log, tmp_path):
    g = pd.read_csv(static_log)
    g[["accel_x", "accel_y", "accel_z"]] = np.nan  # gyro-only: gravity cannot tell increments from rates
    g[["gyro_x", "gyro_y", "gyro_z"]] *= 0.01  # delta-angles over 0.01 s
    p = tmp_path / "gyro_inc.csv"
    g.to_csv(p, index=False)
    r = nb("align", str(p), "--latitude", "40", "--grade", "tactical")
    assert r.returncode == 2 and "below the Earth rate" in r.stderr and "--increments" in r.stderr
    r = nb("align", str(p), "--latitude", "40", "--grade", "tactical", "--increments", "--estimator", "coarse")
    assert "below the Earth rate" not in r.stderr


# ------------------------------------------------------------------------ messages


def test_a_vibrating_static_log_is_aligned_not_refused(tmp_path):
    """0.5 g of broadband vibration per axis: |f| per sample is far from g, its 0.5-s means are not."""
    p = _simulate_spec(tmp_path, "vib", 'motion = "static"\nvibration_m_s2 = 5.0\nduration_s = 120\ngrade = "fog"\n', seed=1)
    r = nb("align", str(p), "--latitude", "40", "--estimator", "coarse", "--json")
    assert r.returncode == 0, r.stderr
