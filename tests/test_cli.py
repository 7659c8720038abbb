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

from .cli_helpers import nb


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

    # a budget far under what isam2 needs on this 2-min record (~0.04 s of CPU), a few timer ticks
    monkeypatch.setattr(dl, "expected_seconds", lambda n, T, b=None: 0.005)
    assert main(["align", str(good), "--latitude", "40", "--json"]) == 2
    cap = capsys.readouterr()
    (line,) = [ln for ln in cap.err.splitlines() if ln.strip()]
    assert line.startswith(f"northbench: error: {good}: isam2 on 12001 samples") and "stopped after 0.005 s" in line
    assert "stopped after" in json.loads(cap.out)["error"]


def test_version_is_the_distributions():
    from importlib.metadata import version

    r = subprocess.run([sys.executable, "-m", "northbench", "--version"], capture_output=True, text=True)
    assert r.returncode == 0 and r.stdout.strip() == f"northbench {version('northbench')}"
