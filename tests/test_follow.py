"""``northbench align --follow``: the real command on a real pipe.

A producer process (``simulate -o - --realtime``) writes at a paced rate into the follower's stdin;
``--until-sigma`` must stop the follower at the first bin node where the heading σ reaches the
threshold (found independently by a batch run reporting at every node), the producer must end quietly
when its reader leaves, a complete stream must end on the batch answer, bad data mid-stream keep the
estimate so far and exit 2 naming the line, SIGINT prints the last estimate and exits 0.
"""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from northbench.estimators import registry
from northbench.scenarios.logio import read_log
from northbench.scenarios.sensors import sensor_model

NB = [sys.executable, "-m", "northbench"]
SIM = ["simulate", "--motion", "carousel", "--grade", "tactical", "--latitude", "45", "--heading", "30", "--seed", "4"]
FOLLOW = ["align", "--follow", "-", "--latitude", "45", "--grade", "tactical"]


def _default_sigint():
    """In the child: SIGINT as a terminal delivers it (a test run as a background job inherits it ignored)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _env():
    return {**os.environ, "PYTHONWARNINGS": "ignore"}


@pytest.fixture(scope="module")
def log(tmp_path_factory):
    p = tmp_path_factory.mktemp("follow") / "carousel.csv"
    subprocess.run(NB + SIM + ["--duration", "240", "-o", str(p), "-q"], check=True, env=_env())
    return p


def _batch_sigmas(log, name="ekf"):
    """Heading σ (deg) at every bin node, from one batch run of an online estimator reporting at each."""
    rec = read_log(log)
    s = sensor_model("tactical")
    s = dataclasses.replace(s, gyro=dataclasses.replace(s.gyro, present=rec.gyro_axes), accel=dataclasses.replace(s.accel, present=rec.accel_axes))
    nodes = rec.time[0] + np.arange(1.0, np.floor(rec.duration) + 1.0)
    e = registry.make(name).align(rec, np.radians(45.0), s, nodes)
    return nodes, np.degrees(e.heading_sigma)


def test_until_sigma_stops_the_follower_at_the_first_node_that_reaches_it_through_a_real_pipe(log):
    nodes, sig = _batch_sigmas(log)
    target = float(np.round(sig[np.searchsorted(-sig, -0.6)] + 1e-4, 4))  # σ passes 0.6° somewhere inside the record
    first = float(nodes[np.flatnonzero(sig <= target)[0]])
    assert 20.0 < first < 200.0
    # the start-up of one command on this machine as loaded now: the producer and the follower each pay it
    t0 = time.perf_counter()
    subprocess.run(NB + SIM + ["--duration", "2", "-o", "-"], capture_output=True, env=_env(), check=True)
    startup = time.perf_counter() - t0
    t0 = time.perf_counter()
    prod = subprocess.Popen(NB + SIM + ["--duration", "240", "-o", "-", "--realtime", "--speed", "40"], stdout=subprocess.PIPE, env=_env())
    fol = subprocess.run(NB + FOLLOW + ["--estimator", "ekf", "--until-sigma", str(target), "--json-lines", "--every", "5"],
                         stdin=prod.stdout, capture_output=True, text=True, timeout=120, env=_env())
    prod.stdout.close()
    assert prod.wait(timeout=30) == 0  # the producer ends quietly when its reader leaves
    wall = time.perf_counter() - t0
    assert fol.returncode == 0, fol.stderr
    lines = [json.loads(x) for x in fol.stdout.splitlines()]
    final = lines[-1]
    assert final["time_s"] == pytest.approx(first, abs=1e-9)
    assert final["heading_sigma_deg"] <= target
    assert all(x["heading_sigma_deg"] > target for x in lines[:-1])  # no earlier update had reached it
    assert len({x["time_s"] for x in lines}) == len(lines)  # each answer once
    # it stopped before the producer would have finished: 6 s of data time at 40×, after both start-ups
    # (a follower that waited for the end of the stream would take all of it)
    assert wall < 240.0 / 40.0 + 2.0 * startup + 1.0, (wall, startup)
    assert "Traceback" not in fol.stderr


def test_a_complete_stream_ends_on_the_batch_answer_with_the_keys_of_align_json(log):
    for name, tol in (("ekf", 1e-9), ("isam2", None)):
        with open(log, "rb") as f:
            fol = subprocess.run(NB + FOLLOW + ["--estimator", name, "--json-lines", "--every", "60"], stdin=f, capture_output=True, text=True, timeout=120, env=_env())
        assert fol.returncode == 0, fol.stderr
        lines = [json.loads(x) for x in fol.stdout.splitlines()]
        assert [round(x["time_s"]) for x in lines] == [60, 120, 180, 240]
        batch = json.loads(subprocess.run(NB + ["align", str(log), "--latitude", "45", "--grade", "tactical", "--estimator", name, "--json"],
                                          capture_output=True, text=True, check=True, env=_env()).stdout)
        assert set(lines[-1]) == set(batch)
        tol = tol if tol is not None else 0.01 * batch["initial_heading_sigma_deg"]
        for k in ("heading_deg", "initial_heading_deg"):
            assert abs(lines[-1][k] - batch[k]) <= tol, (name, k, lines[-1][k], batch[k])


def test_bad_data_mid_stream_keep_the_estimate_so_far_and_exit_2_naming_the_line(log, tmp_path):
    text = log.read_text().splitlines(keepends=True)
    bad_line = 6001  # 1-based input line (header = line 1): t ≈ 60 s
    fields = text[bad_line - 1].split(",")
    for name, bad in (("nan", ",".join(fields[:3] + ["nan"] + fields[4:])), ("malformed", "1.0,2.0\n"),
                      ("backwards", ",".join(["1.0"] + fields[1:]))):
        p = tmp_path / f"{name}.csv"
        p.write_text("".join(text[: bad_line - 1]) + bad + "".join(text[bad_line:]))
        with open(p, "rb") as f:
            fol = subprocess.run(NB + FOLLOW + ["--estimator", "ekf", "--json"], stdin=f, capture_output=True, text=True, timeout=120, env=_env())
        assert fol.returncode == 2, (name, fol.stderr)
        err = [x for x in fol.stderr.splitlines() if x.strip()]
        assert len(err) == 1 and f"line {bad_line}" in err[0] and "Traceback" not in fol.stderr, (name, fol.stderr)
        res = json.loads(fol.stdout)
        assert 50.0 <= res["time_s"] <= 60.0  # the estimate of the data before the fault, not after
        assert res["heading_sigma_deg"] is not None


def test_sigint_prints_the_last_estimate_and_exits_cleanly():
    prod = subprocess.Popen(NB + SIM + ["--duration", "600", "-o", "-", "--realtime", "--speed", "20"], stdout=subprocess.PIPE, env=_env())
    fol = subprocess.Popen(NB + FOLLOW + ["--estimator", "isam2", "--json-lines", "--every", "10"], stdin=prod.stdout,
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env(),
                           preexec_fn=_default_sigint)
    prod.stdout.close()
    seen = [fol.stdout.readline() for _ in range(2)]  # two updates: it is running
    time.sleep(0.5)  # ≈ 10 s of data at 20×: bins beyond the last update
    fol.send_signal(signal.SIGINT)
    out, err = fol.communicate(timeout=60)
    prod.wait(timeout=30)
    assert fol.returncode == 0, err
    assert "Traceback" not in err
    last = json.loads(out.splitlines()[-1])  # the estimate at the interrupt, after the last update shown
    assert last["time_s"] > json.loads(seen[-1])["time_s"]


def test_batch_only_estimators_are_refused_in_one_line(log):
    with open(log, "rb") as f:
        r = subprocess.run(NB + FOLLOW + ["--estimator", "lm"], stdin=f, capture_output=True, text=True, timeout=60, env=_env())
    assert r.returncode == 2
    assert len(r.stderr.strip().splitlines()) == 1 and "batch" in r.stderr and not r.stdout
    r = subprocess.run(NB + ["align", str(log), "--follow", "-", "--latitude", "45"], capture_output=True, text=True, timeout=60, env=_env())
    assert r.returncode == 2 and "not both" in r.stderr


def test_a_file_being_written_is_tailed_until_idle(tmp_path):
    p = tmp_path / "live.csv"
    prod = subprocess.Popen(NB + SIM + ["--duration", "60", "-o", str(p), "--realtime", "--speed", "60", "-q"], env=_env())
    fol = subprocess.run(["timeout", "60"] + NB + ["align", "--follow", str(p), "--latitude", "45", "--grade", "tactical", "--estimator", "ekf",
                                                   "--json-lines", "--every", "20", "--idle", "2"], capture_output=True, text=True, env=_env())
    assert prod.wait(timeout=30) == 0
    assert fol.returncode == 0, fol.stderr
    times = [json.loads(x)["time_s"] for x in fol.stdout.splitlines()]
    assert times == [20.0, 40.0, 60.0]  # every update, to the last node written


def test_data_that_align_refuses_are_refused_mid_stream_too(log, tmp_path):
    text = log.read_text().splitlines(keepends=True)
    zero_g = text[:3001] + [",".join(x.split(",")[:4] + ["0.0", "0.0", "0.0"]) + "\n" for x in text[3001:]]  # accelerometers dead after 30 s
    p = tmp_path / "zero_g.csv"
    p.write_text("".join(zero_g))
    with open(p, "rb") as f:
        r = subprocess.run(NB + FOLLOW + ["--estimator", "ekf", "--json"], stdin=f, capture_output=True, text=True, timeout=120, env=_env())
    assert r.returncode == 2 and "accelerometer magnitude" in r.stderr and "Traceback" not in r.stderr
    assert json.loads(r.stdout)["time_s"] <= 30.0  # the estimate before the dead accelerometers, not after
    with open(log, "rb") as f:
        r = subprocess.run(NB + FOLLOW + ["--compensation", "zeroth"], stdin=f, capture_output=True, text=True, timeout=60, env=_env())
    assert r.returncode == 2 and "zeroth" in r.stderr and not r.stdout
