"""Reliability: numerical edge cases never raise or return NaN, weak cases report an honest σ,
a Dask worker killed mid-campaign and Ctrl-C lose nothing."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from northbench.estimators import registry
from northbench.scenarios import ScenarioSpec, generate
from northbench.scenarios.sensors import GRADE_TABLE, MIXES

from .test_harness import TINY  # the harness tests' tiny campaign (a `runs` placeholder)

ROOT = Path(__file__).resolve().parent.parent
ESTIMATORS = [n for n in ("coarse", "lm", "isam2", "ekf", "ukf", "ekf-rts") if n in registry.names()]
N_SCENARIOS = 1000


def random_spec(rng: np.random.Generator) -> ScenarioSpec:
    grades = list(GRADE_TABLE) + list(MIXES)
    motion = rng.choice(["static", "carousel", "maytag", "random-yaw"])
    return ScenarioSpec(
        motion=str(motion),
        grade=str(rng.choice(grades)),
        latitude_deg=float(rng.uniform(-80, 80)),
        heading_deg=float(rng.uniform(-180, 180)),
        duration_s=float(rng.uniform(8, 40)),
        rate_hz=float(rng.choice([10.0, 25.0, 50.0])),
        yaw_rate_deg_s=float(rng.uniform(-30, 30)),
        bandwidth=float(rng.uniform(0, 10)),
        maytag_dwell_s=float(rng.uniform(2, 10)),
        tilt_deg=float(rng.choice([0.0, 0.0, 2.0, 10.0])),
    )


@pytest.mark.slow
def test_random_scenarios_never_raise_or_return_nan():
    """1,000 random scenarios (all grades, |latitude| ≤ 80°, any heading, static and moving), each
    aligned by two estimators in rotation: no exception, no NaN, positive σ."""
    rng = np.random.default_rng(8)
    bad = []
    for i in range(N_SCENARIOS):
        spec = random_spec(rng)
        rec, tr = generate(spec, i)
        for name in (ESTIMATORS[i % len(ESTIMATORS)], ESTIMATORS[(i + 3) % len(ESTIMATORS)]):
            try:
                e = registry.make(name).align(rec, tr.latitude, tr.sensor, [rec.time[-1] / 2, rec.time[-1]])
            except Exception as ex:  # noqa: BLE001 - the point is to catch anything
                bad.append((i, name, f"{type(ex).__name__}: {ex}"))
                continue
            arrays = [e.heading, e.initial_heading, e.heading_sigma, e.initial_heading_sigma, e.gyro_bias, e.gyro_bias_sigma]
            if any(np.any(np.isnan(a)) for a in arrays) or np.any(e.heading_sigma <= 0) or np.any(e.initial_heading_sigma <= 0):
                bad.append((i, name, "NaN or non-positive sigma"))
    assert not bad, f"{len(bad)} failures, first: {bad[:5]}"


WEAK = {
    # static with a gyro bias prior far above the Earth rate: heading and bias cannot be told apart
    "static-unknown-bias": dict(motion="static", grade="tactical", gyro_bias_sigma_deg_h=100.0, duration_s=120.0, rate_hz=25.0),
    # a very short record
    "short": dict(motion="carousel", grade="tactical", duration_s=5.0, rate_hz=100.0),
    # consumer gyros: a bias of ~1 deg/s dwarfs the Earth rate (15 deg/h)
    "consumer": dict(motion="static", grade="consumer", duration_s=30.0, rate_hz=25.0),
}


@pytest.mark.slow
@pytest.mark.parametrize("case", list(WEAK))
@pytest.mark.parametrize("name", ESTIMATORS)
def test_weakly_observable_sigma_covers_the_error(case, name):
    """Unobservable or weakly observable: the reported σ covers the error (mean heading NEES ≤ 3)."""
    nees = []
    for i in range(12):
        rec, tr = generate(ScenarioSpec(**WEAK[case]), 100 + i)
        e = registry.make(name).align(rec, tr.latitude, tr.sensor)
        err = np.angle(np.exp(1j * (e.initial_heading[-1] - tr.heading0)))
        s = e.initial_heading_sigma[-1]
        nees.append(0.0 if not np.isfinite(s) else (err / s) ** 2)
    assert np.mean(nees) <= 3.0, f"{name} on {case}: mean NEES {np.mean(nees):.2f} (σ too small for the error)"




def _strip(df):
    import re

    t = re.compile(r"wall|elapsed|runtime|seconds|real.?time|timestamp|created|host|worker|pid", re.I)
    return df.drop(columns=[c for c in df.columns if t.search(c)]).sort_values(["point", "estimator", "seed_index", "t_s"]).reset_index(drop=True)


@pytest.mark.slow  # a real Dask cluster and a killed worker: the slow step
def test_dask_worker_killed_mid_campaign_still_completes(tmp_path):
    from dask.distributed import Client, LocalCluster

    from northbench.compare.campaign import Campaign
    from northbench.compare.runner import run_campaign

    p = tmp_path / "tiny.toml"
    p.write_text(TINY.format(runs=6))
    ref = run_campaign(Campaign.from_toml(p), executor="serial", results=tmp_path / "ref")
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, Client(cluster) as client:
        out = tmp_path / "dask"
        result = {}

        def go():
            result["df"] = run_campaign(Campaign.from_toml(p), executor="dask", scheduler=cluster.scheduler_address, results=out)

        th = threading.Thread(target=go)
        th.start()
        deadline = time.time() + 120
        while time.time() < deadline and not ((out / "tiny").exists() and any((out / "tiny").glob("*.parquet"))):
            time.sleep(0.05)
        pids = list(client.run(os.getpid).values())
        os.kill(pids[0], signal.SIGKILL)  # the nanny restarts it; its tasks are rescheduled
        th.join(timeout=300)
        assert not th.is_alive()
    pd.testing.assert_frame_equal(_strip(ref), _strip(result["df"]), check_exact=True)


@pytest.mark.slow  # a real SIGINT mid-campaign and a resume: the slow step
def test_ctrl_c_stops_cleanly_and_keeps_what_is_finished(tmp_path):
    p = tmp_path / "tiny.toml"
    p.write_text(TINY.format(runs=8))
    out = tmp_path / "res"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen([sys.executable, "-m", "northbench", "run", str(p), "--executor", "serial", "--results", str(out)],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))  # as from a terminal (a background job inherits it ignored)
    deadline = time.time() + 120
    while time.time() < deadline and proc.poll() is None and not ((out / "tiny").exists() and any((out / "tiny").glob("*.parquet"))):
        time.sleep(0.02)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    files = list((out / "tiny").glob("*.parquet"))
    assert files
    for f in files:
        pd.read_parquet(f)  # every file kept is complete
    r = subprocess.run([sys.executable, "-m", "northbench", "run", str(p), "--executor", "serial", "--results", str(out)],
                       cwd=ROOT, capture_output=True, text=True, env=env, timeout=600)
    assert r.returncode == 0, r.stderr


def test_scan_removes_a_killed_writers_temporary_files_and_keeps_a_live_ones(tmp_path):
    """The store and the shared atomic writer agree on the temporary file's name: the writer's pid before
    ``.tmp``. A scan removes the left-overs of dead writers (and of the store's earlier ``.<key>.<pid>.tmp``)
    and keeps the file of a writer still alive."""
    from northbench.compare.store import _TMP_RE, ResultsStore
    from northbench.scenarios import atomic

    w = tmp_path / "w"
    w.mkdir()
    with atomic._atomic_open(w / "k.parquet", "wb") as f:
        f.write(b"x")
        (tmp,) = os.listdir(w)
    assert _TMP_RE.match(tmp) and tmp.startswith(".k.parquet.") and tmp.rsplit(".", 2)[-2] == str(os.getpid())

    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    store = ResultsStore(tmp_path / "r", "c")
    store.dir.mkdir(parents=True)
    live = f".k1.parquet.abc_12xy.{os.getppid()}.tmp"
    for name in (f".k1.parquet.abc_12xy.{dead.pid}.tmp", f".k2.{dead.pid}.tmp", live):
        (store.dir / name).write_bytes(b"partial")
    assert store.scan() == set()
    assert os.listdir(store.dir) == [live]
