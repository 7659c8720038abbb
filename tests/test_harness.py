"""Campaigns, the results store and the runner: validation, CLI, executors, resume, corruption."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from northbench.compare.campaign import Campaign, CampaignError, load_campaign
from northbench.compare.runner import RunStats, execute_unit, run_campaign
from northbench.compare.store import StoreWarning, load

ROOT = Path(__file__).resolve().parent.parent
TIMING = re.compile(r"wall|elapsed|runtime|seconds|real.?time|timestamp|created|host|worker|pid", re.I)

TINY = """
[campaign]
name = "tiny"
runs = {runs}
seed = 7
eval_times_s = [10, 20]

[scenario]
duration_s = 20
rate_hz = 50
grade = "tactical"

[grid]
motion = ["carousel", "static"]

[[estimator]]
name = "coarse"

[[estimator]]
name = "isam2"
params = {{ bin_s = 2.0 }}
"""


def tiny(runs=2, **over) -> dict:
    import tomllib

    d = tomllib.loads(TINY.format(runs=runs))
    for k, v in over.items():
        d[k] = v
    return d


def write(tmp_path, text, name="c.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def strip(df: pd.DataFrame) -> pd.DataFrame:
    return df.drop(columns=[c for c in df.columns if TIMING.search(c)]).reset_index(drop=True)


def cli(*args, cwd=None, timeout=300):
    env = dict(os.environ, PYTHONWARNINGS="default")
    return subprocess.run([sys.executable, "-m", "northbench", *args], cwd=cwd or ROOT, capture_output=True, text=True, timeout=timeout, env=env)


# ---------------------------------------------------------------------------------------------------
# validation
BAD = [
    ("[campaign]\nrunz = 2\n", r"^c\.toml: campaign\.runz: unknown key"),
    ("[campaign]\nruns = 'x'\n", r"^c\.toml: campaign\.runs: expected an integer in \[1, \d+\], got 'x'"),
    ("[campaign]\nruns = 0\n", r"^c\.toml: campaign\.runs: expected an integer"),
    ("[campaign]\neval_times_s = [10, 5]\n", r"^c\.toml: campaign\.eval_times_s: expected strictly increasing"),
    ("[scenario]\nduration_s = -5\n", r"^c\.toml: scenario\.duration_s: expected a duration in \(0, 86400\] s, got -5"),
    ("[scenario]\nspeed = 3\n", r"^c\.toml: scenario\.speed: unknown key"),
    ("[grid]\nlatitude_deg = [10, 95]\n", r"^c\.toml: grid\.latitude_deg\[1\]: expected a latitude in \[-90, 90\] degrees, got 95"),
    ("[grid]\nmotion = 'static'\n", r"^c\.toml: grid\.motion: expected a non-empty list of values"),
    ("[grid]\nwobble = [1]\n", r"^c\.toml: grid\.wobble: unknown scenario key"),
    ("[extra]\na = 1\n", r"^c\.toml: extra: unknown table"),
]


@pytest.mark.parametrize("snippet,pattern", BAD, ids=[f"bad{i}" for i in range(len(BAD))])
def test_campaign_validation_names_the_key_path(tmp_path, snippet, pattern):
    base = '[[estimator]]\nname = "coarse"\n'
    p = write(tmp_path, snippet + base)
    with pytest.raises(CampaignError) as e:
        Campaign.from_toml(p)
    msg = str(e.value)
    assert "\n" not in msg
    assert re.search(pattern, msg), msg


@pytest.mark.parametrize(
    "est,pattern",
    [
        ('name = "lm"\nparams = { bin_s = "x" }', r"^c\.toml: estimator\[1\]\.params\.bin_s: expected a number in \[0\.01, 60\] s, got 'x'$"),
        ('name = "lm"\nparams = { bin_s = 600 }', r"estimator\[1\]\.params\.bin_s: expected a number in \[0\.01, 60\] s, got 600"),
        ('name = "lm"\nparams = { binsize = 1 }', r"estimator\[1\]\.params\.binsize: unknown hyper-parameter of 'lm'"),
        ('name = "lm"\nparams = { starts = 1.5 }', r"estimator\[1\]\.params\.starts: expected an integer"),
        ('name = "nosuch"', r"estimator\[1\]\.name: unknown estimator 'nosuch'"),
        ('name = "lm"\ncolour = 1', r"estimator\[1\]\.colour: unknown key"),
        ('name = "coarse"', r"estimator\[1\]\.label: 'coarse' is already used by estimator\[0\]"),
        ('name = "lm"\ninitial_heading_error_deg = 5', r"estimator\[1\]\.initial_heading_error_deg: estimator 'lm' takes no initial heading"),
        ('name = "lm"\nlabel = "x"\ninitial_heading_error_deg = -1', r"estimator\[1\]\.initial_heading_error_deg: expected a number in \(0, 180\]"),
    ],
)
def test_estimator_validation(tmp_path, est, pattern):
    p = write(tmp_path, f'[[estimator]]\nname = "coarse"\n[[estimator]]\n{est}\n')
    with pytest.raises(CampaignError) as e:
        Campaign.from_toml(p)
    assert "\n" not in str(e.value) and re.search(pattern, str(e.value)), str(e.value)


def test_campaign_file_errors(tmp_path):
    with pytest.raises(CampaignError, match="campaign file not found"):
        load_campaign(tmp_path / "missing.toml")
    with pytest.raises(CampaignError, match=r"no such campaign \(looked for reports/nosuch\.toml .*built-in specs"):
        load_campaign("nosuch")
    with pytest.raises(CampaignError, match="not valid TOML"):
        load_campaign(write(tmp_path, "[campaign\n"))
    with pytest.raises(CampaignError, match="needs at least one estimator"):
        load_campaign(write(tmp_path, "[campaign]\nruns = 1\n"))


def test_shipped_smoke_campaign_is_valid_and_lists_all_five():
    import tomllib

    from northbench.estimators import registry

    raw = tomllib.loads((ROOT / "reports" / "smoke.toml").read_text())
    assert [e["name"] for e in raw["estimator"]] == ["coarse", "lm", "isam2", "ekf", "ukf"]
    assert {"ekf", "ukf"} <= set(registry.names())
    camp = load_campaign("smoke")
    assert {e.name for e in camp.estimators} == {"coarse", "lm", "isam2", "ekf", "ukf"}
    assert len(camp.keys()) == 20


# ---------------------------------------------------------------------------------------------------
# keys and seeds
def test_keys_and_data_do_not_depend_on_other_estimators_or_grid_values():
    a = Campaign.from_mapping(tiny())
    more = tiny()
    more["estimator"] = more["estimator"] + [{"name": "lm", "params": {"bin_s": 2.0}}]
    more["grid"] = {"motion": ["maytag", "carousel", "static"]}
    b = Campaign.from_mapping(more)
    ka, kb = set(a.keys()), set(b.keys())
    assert ka < kb and len(kb) == len(ka) * 3 // 2 * 3 // 2
    ua = {u.id: u for u in a.units()}
    ub = {u.id: u for u in b.units()}
    assert set(ua) < set(ub)
    # the same unit gives the same data and rows whatever other estimators ran on it
    u = next(iter(ua.values()))
    ra = {k: c for k, c, _ in execute_unit(u)}
    rb = {k: c for k, c, _ in execute_unit(ub[u.id])}
    for k in ra:
        for col in ("heading_err_deg", "initial_heading_true_deg", "crlb_initial_heading_deg"):
            assert np.array_equal(np.asarray(ra[k][col]), np.asarray(rb[k][col]), equal_nan=True)
    # 1 and 1.0 are one configuration; a changed hyper-parameter is another key
    c = tiny()
    c["estimator"] = [{"name": "isam2", "params": {"bin_s": 2}}]
    d = tiny()
    d["estimator"] = [{"name": "isam2", "params": {"bin_s": 2.0}}]
    e = tiny()
    e["estimator"] = [{"name": "isam2", "params": {"bin_s": 1.0}}]
    kc, kd, ke = (Campaign.from_mapping(x).keys() for x in (c, d, e))
    assert kc == kd and not set(kc) & set(ke)


def test_eval_every_and_quick_runs():
    d = tiny(runs=5)
    d["campaign"] = {"name": "q", "runs": 5, "eval_every_s": 7.5}
    camp = Campaign.from_mapping(d)
    u = next(camp.units())
    assert u.eval_times == [7.5, 15.0, 20.0]
    assert camp.quick_runs == 3 and len(camp.keys(quick=True)) == 2 * 3 * 2


# ---------------------------------------------------------------------------------------------------
# runner and store
def test_serial_run_resume_and_failures_recorded(tmp_path):
    d = tiny()
    d["estimator"] = d["estimator"] + [{"name": "coarse", "label": "coarse-xz"}]
    d["scenario"] = {**d["scenario"]}
    camp = Campaign.from_mapping(d)
    st = RunStats()
    df = run_campaign(camp, executor="serial", results=tmp_path, stats=st)
    assert st.computed == 2 * 2 * 3 and len(df) == st.computed * 2
    assert set(df["estimator"]) == {"coarse", "isam2", "coarse-xz"}
    assert df["point"].iloc[0].startswith('{"motion":') and "motion" in df.columns
    assert df["heading_err_deg"].between(-180, 180).all()
    assert (df["crlb_initial_heading_deg"] > 0).all()
    st2 = RunStats()
    df2 = run_campaign(camp, executor="serial", results=tmp_path, stats=st2)
    assert st2.computed == 0 and st2.stored == st.computed
    pd.testing.assert_frame_equal(strip(df), strip(df2), check_exact=True)
    # the rows a run returns (the tables it wrote, kept in memory) are its files' rows, timings included
    pd.testing.assert_frame_equal(df, load(tmp_path, "tiny"), check_exact=True)

    # an estimator that raises is recorded, not fatal: coarse needs three gyro axes
    f = tiny(runs=1)
    f["campaign"] = {"name": "fails", "runs": 1}
    f["scenario"] = {**f["scenario"], "gyro_axes": "xz"}
    f["estimator"] = [{"name": "coarse"}]
    out = run_campaign(f, executor="serial", results=tmp_path)
    assert len(out) == 2 and out["failed"].all() and out["error"].str.contains("UnsupportedInput").all()
    assert out["heading_err_deg"].isna().all()


def test_runs_of_a_changed_configuration_are_retired_and_revived(tmp_path):
    full = Campaign.from_mapping(tiny(runs=1))
    a = run_campaign(full, executor="serial", results=tmp_path)
    d = tiny(runs=1)
    d["estimator"] = d["estimator"][:1]  # isam2 removed
    b = run_campaign(d, executor="serial", results=tmp_path)
    assert set(b["estimator"]) == {"coarse"} and set(load(tmp_path, "tiny")["estimator"]) == {"coarse"}
    assert len(list((tmp_path / "tiny").glob("*.parquet.stale"))) == 2
    st = RunStats()
    c = run_campaign(full, executor="serial", results=tmp_path, stats=st)  # back: nothing recomputed
    assert st.computed == 0 and st.stored == 4 and not list((tmp_path / "tiny").glob("*.stale"))
    pd.testing.assert_frame_equal(strip(a), strip(c), check_exact=True)


def test_corrupted_file_is_recomputed_with_a_warning(tmp_path):
    camp = Campaign.from_mapping(tiny(runs=1))
    ref = run_campaign(camp, executor="serial", results=tmp_path)
    files = sorted((tmp_path / "tiny").glob("*.parquet"))
    victim = files[1]
    data = victim.read_bytes()
    victim.write_bytes(data[: len(data) // 2])  # truncated
    (tmp_path / "tiny" / f".{files[0].stem}.99999999.tmp").write_bytes(b"PAR1 half")  # a killed writer's temp
    st = RunStats()
    with pytest.warns(StoreWarning, match="unreadable results file"):
        again = run_campaign(camp, executor="serial", results=tmp_path, stats=st)
    assert st.computed == 1 and st.stored == len(files) - 1
    pd.testing.assert_frame_equal(strip(ref), strip(again), check_exact=True)
    assert not list((tmp_path / "tiny").glob(".*.tmp"))
    assert (tmp_path / "tiny" / (victim.name + ".corrupt")).exists()


@pytest.mark.slow  # three executors end to end (the shared harness check runs it too): the slow step
def test_dask_and_processes_give_the_same_rows_as_serial(tmp_path):
    camp = Campaign.from_mapping(tiny())
    a = run_campaign(camp, executor="serial", results=tmp_path / "a")
    b = run_campaign(camp, executor="dask", jobs=2, results=tmp_path / "b")
    c = run_campaign(camp, executor="processes", jobs=2, results=tmp_path / "c")
    assert len(a) == 2 * 2 * 2 * 2
    pd.testing.assert_frame_equal(strip(a), strip(b), check_exact=True)
    pd.testing.assert_frame_equal(strip(a), strip(c), check_exact=True)
    assert sorted(p.name for p in (tmp_path / "a" / "tiny").iterdir()) == sorted(p.name for p in (tmp_path / "b" / "tiny").iterdir())


def test_filter_aiding_is_seeded_and_paired():
    d = tiny(runs=2)
    d["estimator"] = [{"name": "ekf", "initial_heading_error_deg": 5}, {"name": "ekf", "label": "ekf-10", "initial_heading_error_deg": 10}]
    camp = Campaign.from_mapping(d)
    u = next(camp.units())
    rows = {c["estimator"][0]: c for _, c, _ in execute_unit(u)}
    a5, a10 = rows["ekf"]["aid_heading_deg"][0], rows["ekf-10"]["aid_heading_deg"][0]
    t0 = rows["ekf"]["initial_heading_true_deg"][0]
    d5 = (a5 - t0 + 180) % 360 - 180
    d10 = (a10 - t0 + 180) % 360 - 180
    assert abs(d5) <= 5 and d10 == pytest.approx(2 * d5)  # same u, scaled by e
    assert rows["ekf"]["initial_heading_error_deg"][0] == 5.0


# ---------------------------------------------------------------------------------------------------
# the CLI
def test_cli_run_writes_rows_and_prints_a_summary(tmp_path):
    p = write(tmp_path, TINY.format(runs=1))
    r = cli("run", str(p), "--executor", "serial", "--results", str(tmp_path / "res"))
    assert r.returncode == 0, r.stderr
    assert "tiny: 4 runs" in r.stdout and "RMS init" in r.stdout
    df = load(tmp_path / "res", "tiny")
    assert len(df) == 8 and set(df["estimator"]) == {"coarse", "isam2"}
    r2 = cli("run", str(p), "--executor", "serial", "--results", str(tmp_path / "res"))
    assert r2.returncode == 0 and "0 computed, 4 already stored" in r2.stdout


@pytest.mark.parametrize(
    "text,needle",
    [
        (TINY.format(runs=1).replace("duration_s = 20", "duration_s = 'long'"), "c.toml: scenario.duration_s: expected a duration"),
        (TINY.format(runs=1) + '[[estimator]]\nname = "lm"\nparams = { bin_s = "x" }\n', "c.toml: estimator[2].params.bin_s: expected a number in [0.01, 60] s, got 'x'"),
        ("[campaign\n", "c.toml: not valid TOML"),
    ],
)
def test_cli_bad_campaign_exits_2_with_one_line(tmp_path, text, needle):
    p = write(tmp_path, text)
    r = cli("run", str(p), "--executor", "serial", "--results", str(tmp_path / "res"))
    assert r.returncode == 2
    lines = [x for x in r.stderr.splitlines() if x.strip()]
    assert len(lines) == 1 and needle in lines[0] and "Traceback" not in r.stderr + r.stdout, r.stderr
    assert not (tmp_path / "res").exists()


def test_cli_missing_campaign_name(tmp_path):
    r = cli("run", "no-such-campaign", "--results", str(tmp_path / "res"), cwd=tmp_path)
    assert r.returncode == 2 and "no such campaign" in r.stderr and "Traceback" not in r.stderr


def test_sigkill_midway_then_resume_matches_uninterrupted(tmp_path):
    text = TINY.format(runs=6)
    p = write(tmp_path, text)
    ref = run_campaign(Campaign.from_toml(p), executor="serial", results=tmp_path / "ref")
    planned = len(ref) // 2
    out = tmp_path / "killed"
    proc = subprocess.Popen([sys.executable, "-m", "northbench", "run", str(p), "--executor", "serial", "--results", str(out)], cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while time.time() < deadline and proc.poll() is None:
        if (out / "tiny").is_dir() and any((out / "tiny").glob("*.parquet")):
            break
        time.sleep(0.02)
    if proc.poll() is None:
        os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    n_before = len(list((out / "tiny").glob("*.parquet")))
    assert n_before >= 1
    r = cli("run", str(p), "--executor", "serial", "--results", str(out))
    assert r.returncode == 0, r.stderr
    m = re.search(r"(\d+) computed, (\d+) already stored", r.stdout)
    assert m and int(m.group(1)) == planned - n_before and int(m.group(2)) == n_before
    pd.testing.assert_frame_equal(strip(ref), strip(load(out, "tiny")), check_exact=True)


def test_compaction_keeps_rows_resumability_and_staleness(tmp_path):
    from northbench.compare.store import COMPACTED, ResultsStore

    camp = Campaign.from_toml(write(tmp_path, TINY.format(runs=3)))
    ref = run_campaign(camp, executor="serial", results=tmp_path / "r")
    store = ResultsStore(tmp_path / "r", "tiny")
    runs, merged = store.compact()
    assert runs == merged == len(camp.keys()) and not list(store.dir.glob("*.parquet")) and (store.dir / COMPACTED).is_file()
    st = RunStats()
    again = run_campaign(camp, executor="serial", results=tmp_path / "r", stats=st)
    assert st.computed == 0 and st.stored == len(camp.keys())
    strip = lambda df: df.drop(columns=["wall_time_s", "real_time_factor"]).sort_values(["key", "t_s"]).reset_index(drop=True)  # noqa: E731
    pd.testing.assert_frame_equal(strip(ref), strip(again), check_exact=True)
    # more runs: computed into files of their own beside the compacted ones, then merged again
    more = Campaign.from_toml(write(tmp_path, TINY.format(runs=5)))
    st = RunStats()
    run_campaign(more, executor="serial", results=tmp_path / "r", stats=st)
    assert st.stored == len(camp.keys()) and st.computed == len(more.keys()) - len(camp.keys())
    assert store.compact() == (len(more.keys()), st.computed)
    # a configuration that is no longer asked for is not served
    fewer = Campaign.from_toml(write(tmp_path, TINY.format(runs=2)))
    assert len(run_campaign(fewer, executor="serial", results=tmp_path / "r")["key"].unique()) == len(fewer.keys())
    r = cli("store", "compact", "--results", str(tmp_path / "r"))
    assert r.returncode == 0 and "compacted.pq" in r.stdout


def test_a_row_does_not_depend_on_the_other_tasks_of_its_unit(tmp_path):
    """A resumed unit computes only its missing tasks: each task's rows must equal those of the full unit."""
    camp = Campaign.from_toml(write(tmp_path, TINY.format(runs=1)))
    full = next(camp.units())
    rows = {k: c for k, c, _ in execute_unit(full)}
    for t in full.tasks:
        alone = next(camp.units())
        alone.tasks = [t]
        (k, c, _), = execute_unit(alone)
        for col, v in c.items():
            if col in ("wall_time_s", "real_time_factor"):
                continue
            assert np.array_equal(np.asarray(v), np.asarray(rows[k][col])) or pd.Series(v).equals(pd.Series(rows[k][col])), (t.estimator.label, col)


def test_rows_served_from_committed_runs_alone_keep_their_column_types(tmp_path):
    """A render on a fresh clone serves every row from the committed runs; those rows must come back
    as they were committed (an integer grid stays integer, an all-NaN float column stays float), so
    that re-committing them changes nothing."""
    from northbench.compare import committed

    camp = {"campaign": {"name": "types", "runs": 2, "seed": 3}, "scenario": {"motion": "static", "duration_s": 20}, "grid": {"tilt_deg": [0, 2]}, "estimator": [{"name": "coarse"}]}
    made = run_campaign(camp, executor="serial", results=tmp_path / "a", progress=False)
    assert made["tilt_deg"].dtype.kind == "i"
    runs, layer = committed.lean(made)
    names = committed.write(tmp_path / "runs", "types", runs, layer, None)
    st = RunStats()
    served = run_campaign(camp, executor="serial", results=tmp_path / "empty", progress=False, stats=st, committed=tmp_path / "runs")
    assert st.computed == 0 and st.committed == 4
    assert served["tilt_deg"].dtype.kind == "i"
    assert served["crlb_initial_heading_aided_deg"].dtype.kind == "f"
    # re-committing the served rows writes the same bytes
    again = committed.write(tmp_path / "again", "types", *committed.lean(served), None)
    assert again == names and all((tmp_path / "again" / n).read_bytes() == (tmp_path / "runs" / n).read_bytes() for n in names)
    # and the view of the served rows is the view of the computed ones
    pd.testing.assert_frame_equal(committed.view(served).drop(columns=["wall_time_s", "real_time_factor"]), committed.view(made).drop(columns=["wall_time_s", "real_time_factor"]), check_like=True)
