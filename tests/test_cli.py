"""The command line: simulate / align / list, and bad input refused with one line, exit 2, nothing written."""

import json
import os
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from northbench.scenarios.spec import ScenarioSpec, SpecError

NB = [sys.executable, "-m", "northbench"]
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def nb(*args, cwd=None):
    env = dict(os.environ, PYTHONPATH=ROOT, MPLBACKEND="Agg")
    return subprocess.run(NB + list(args), capture_output=True, text=True, cwd=cwd, env=env, timeout=300)


@pytest.fixture(scope="module")
def good(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli")
    r = nb("simulate", "--motion", "carousel", "--yaw-rate", "6", "--grade", "tactical", "--latitude", "40", "--heading", "10",
           "--duration", "120", "--rate-hz", "100", "--seed", "3", "-o", str(d / "good.csv"))
    assert r.returncode == 0, r.stderr
    return d / "good.csv"


def test_simulate_writes_log_and_truth(good):
    t = json.loads(good.with_name("good.truth.json").read_text())
    assert abs(t["heading0_deg"] - 10.0) < 1e-9 and t["latitude_deg"] == 40.0
    assert t["crlb_heading_deg"] > 0 and t["crlb_heading_end_deg"] > 0
    df = pd.read_csv(good)
    assert list(df.columns) == ["time", "gyro_x", "gyro_y", "gyro_z", "accel_x", "accel_y", "accel_z"]
    assert len(df) == 120 * 100 + 1


def test_align_json_and_text(good):
    r = nb("align", str(good), "--latitude", "40", "--grade", "tactical", "--json")
    assert r.returncode == 0, r.stderr
    o = json.loads(r.stdout)
    for k in ("estimator", "heading_deg", "heading_sigma_deg", "initial_heading_deg", "initial_heading_sigma_deg", "gyro_bias_deg_h"):
        assert k in o
    truth = json.loads(good.with_name("good.truth.json").read_text())
    err = (o["initial_heading_deg"] - truth["heading0_deg"] + 180) % 360 - 180
    assert abs(err) <= 5 * o["initial_heading_sigma_deg"]  # a 5-sigma consistency bound for one run
    r = nb("align", str(good), "--latitude", "40", "--estimator", "coarse")
    assert r.returncode == 0 and "initial heading" in r.stdout


def test_align_says_when_heading_is_unobservable(tmp_path):
    r = nb("simulate", "--motion", "static", "--grade", "consumer", "--latitude", "40", "--duration", "60", "--seed", "1", "-q", "-o", str(tmp_path / "s.csv"))
    assert r.returncode == 0, r.stderr
    r = nb("align", str(tmp_path / "s.csv"), "--latitude", "40", "--grade", "consumer", "--json")
    assert r.returncode == 0, r.stderr
    o = json.loads(r.stdout)
    assert o["observable"] is False and "not observable" in o["message"]


def test_list():
    r = nb("list", "estimators")
    assert r.returncode == 0
    for name in ("coarse", "lm", "isam2"):
        assert name in r.stdout


def _bad_logs(good, d):
    g = pd.read_csv(good)
    g.rename(columns={"gyro_y": "gy"}).to_csv(d / "missing_col.csv", index=False)
    x = g.copy(); x.loc[500, "gyro_x"] = np.nan; x.to_csv(d / "nan.csv", index=False)
    x = g.copy(); x.loc[700, "accel_z"] = np.inf; x.to_csv(d / "inf.csv", index=False)
    x = g.copy(); x.loc[300, "time"] = x.loc[200, "time"]; x.to_csv(d / "time_back.csv", index=False)
    x = g.copy(); x[["gyro_x", "gyro_y", "gyro_z"]] = np.degrees(x[["gyro_x", "gyro_y", "gyro_z"]]); x.to_csv(d / "deg_per_s.csv", index=False)
    x = g.copy(); x[["accel_x", "accel_y", "accel_z"]] /= 9.80665; x.to_csv(d / "g_units.csv", index=False)
    g.drop(index=range(3000, 4000)).to_csv(d / "gap.csv", index=False)
    g.head(0).to_csv(d / "empty.csv", index=False)
    g.head(5).to_csv(d / "too_short.csv", index=False)
    (d / "garbage.csv").write_text("this is not,a log\n\x00\x01\n")


BAD = [
    ["align", "missing_col.csv", "--latitude", "40", "--json"],
    ["align", "nan.csv", "--latitude", "40"],
    ["align", "inf.csv", "--latitude", "40"],
    ["align", "time_back.csv", "--latitude", "40"],
    ["align", "deg_per_s.csv", "--latitude", "40"],
    ["align", "g_units.csv", "--latitude", "40"],
    ["align", "gap.csv", "--latitude", "40"],
    ["align", "empty.csv", "--latitude", "40"],
    ["align", "too_short.csv", "--latitude", "40"],
    ["align", "garbage.csv", "--latitude", "40"],
    ["align", "nothere.csv", "--latitude", "40"],
    ["align", "good.csv", "--latitude", "95"],
    ["align", "good.csv", "--latitude", "89.8"],
    ["align", "good.csv", "--latitude", "40", "--estimator", "nosuch"],
    ["align", "good.csv", "--latitude", "40", "--bin", "-1"],
    ["align", "good.csv", "--latitude", "40", "--bin", "1e9"],
    ["align", "good.csv"],
    ["simulate", "--grade", "platinum", "-o", "x.csv"],
    ["simulate", "--duration", "-5", "-o", "y.csv"],
    ["simulate", "--motion", "wobble", "-o", "z.csv"],
    ["simulate", "-o", "w.txt"],
    ["run", "nosuch.toml"],
    ["frobnicate"],
]


@pytest.mark.parametrize("args", BAD, ids=[" ".join(a[:2]) + ("-" + a[-1] if len(a) > 2 else "") for a in BAD])
def test_bad_input_one_line_exit_2_nothing_written(good, tmp_path, args):
    import shutil

    shutil.copy(good, tmp_path / "good.csv")
    _bad_logs(good, tmp_path)
    before = sorted(os.listdir(tmp_path))
    r = nb(*args, cwd=tmp_path)
    assert r.returncode == 2, (r.returncode, r.stderr)
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, r.stderr
    assert "Traceback" not in r.stderr + r.stdout
    assert sorted(os.listdir(tmp_path)) == before


_values = st.one_of(st.none(), st.booleans(), st.integers(-10**6, 10**6), st.floats(allow_nan=True, allow_infinity=True),
                    st.text(max_size=12), st.lists(st.floats(-1e3, 1e3), max_size=4))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.dictionaries(st.sampled_from(sorted(ScenarioSpec.__dataclass_fields__) + ["bogus", "latitude"]), _values, max_size=6))
def test_spec_validation_never_crashes(data):
    try:
        ScenarioSpec.from_mapping(data)
    except SpecError as e:
        assert "\n" not in str(e) and str(e).startswith("scenario")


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


def test_simulate_messages_name_flags_and_target(tmp_path):
    r = nb("simulate", "--duration", "-5", "-o", str(tmp_path / "y.csv"))
    assert r.returncode == 2 and "--duration" in r.stderr and "duration_s" not in r.stderr
    r = nb("simulate", "--latitude", "89.5", "-o", str(tmp_path / "p.csv"))
    assert r.returncode == 2 and "--latitude 89.5" in r.stderr and "pole" in r.stderr
    r = nb("simulate", "--duration", "10", "-o", str(tmp_path / "nodir" / "x.csv"))
    assert r.returncode == 2 and str(tmp_path / "nodir" / "x.csv") in r.stderr and ".tmp" not in r.stderr
    assert os.listdir(tmp_path) == []


def test_align_messages(good, tmp_path):
    d = tmp_path / "adir"
    d.mkdir()
    r = nb("align", str(d), "--latitude", "40")
    assert r.returncode == 2 and "a directory" in r.stderr and "(none)" not in r.stderr
    r = nb("align", "--help")
    assert r.returncode == 0 and "default isam2" in " ".join(r.stdout.split())
    r = nb("align", str(good), "--latitude", "89.8", "--json")
    assert r.returncode == 2 and "pole" in json.loads(r.stdout)["error"]
    r = nb("align", str(good), "--latitude", "40", "--estimator", "coarse", "--json")  # a carousel log
    o = json.loads(r.stdout)
    assert not o["observable"] and "assumes a static platform" in o["message"] and "rotation (carousel" not in o["message"]


def test_align_stops_at_its_deadline(good, monkeypatch, capsys):
    import northbench.estimators.deadline as dl
    from northbench.compare.cli import main

    monkeypatch.setattr(dl, "expected_seconds", lambda n, T, b=None: 0.05)
    assert main(["align", str(good), "--latitude", "40", "--json"]) == 2
    cap = capsys.readouterr()
    (line,) = [ln for ln in cap.err.splitlines() if ln.strip()]
    assert line.startswith(f"northbench: error: {good}: isam2 on 12001 samples") and "stopped after 0.05 s" in line
    assert "stopped after" in json.loads(cap.out)["error"]


def test_version_is_the_distributions():
    from importlib.metadata import version

    r = subprocess.run([sys.executable, "-m", "northbench", "--version"], capture_output=True, text=True)
    assert r.returncode == 0 and r.stdout.strip() == f"northbench {version('northbench')}"


def test_a_vibrating_static_log_is_aligned_not_refused(tmp_path):
    """0.5 g of broadband vibration per axis: |f| per sample is far from g, its 0.5-s means are not."""
    p = _simulate_spec(tmp_path, "vib", 'motion = "static"\nvibration_m_s2 = 5.0\nduration_s = 120\ngrade = "fog"\n', seed=1)
    r = nb("align", str(p), "--latitude", "40", "--estimator", "coarse", "--json")
    assert r.returncode == 0, r.stderr
