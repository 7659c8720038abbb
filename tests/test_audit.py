"""The audit: a seeded random sample of a report's committed runs recomputed and compared within the
behaviour lock's tolerance; an altered committed file fails it with the row named."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from northbench.compare import audit, committed
from northbench.compare.cli import main
from northbench.compare.report_spec import load_spec

ROOT = Path(__file__).resolve().parent.parent
SEED = 20261225


def _drawn(name: str, fraction: float, seed: int) -> dict:
    """The units the audit draws, per campaign name (the same draw as ``audit.audit``)."""
    spec = load_spec(name)
    rng = np.random.default_rng(seed)
    return {spec.campaign(cid, "full").name: audit.sample_units(list(spec.campaign(cid, "full").units()), fraction, rng) for cid in spec.campaigns}


def test_the_sample_is_seeded_and_covers_the_fraction():
    a, b = _drawn("summary", 0.05, SEED), _drawn("summary", 0.05, SEED)
    assert {k: [u.id for u in v] for k, v in a.items()} == {k: [u.id for u in v] for k, v in b.items()}
    assert all(len(v) == 4 for v in a.values())  # ceil(0.05 x 80 units) per campaign
    assert [u.id for u in _drawn("summary", 0.05, SEED + 1)["summary-carousel"]] != [u.id for u in a["summary-carousel"]]


def test_an_altered_committed_run_fails_the_audit_with_the_row_named(tmp_path, capsys, monkeypatch):
    runs = tmp_path / "runs"
    shutil.copytree(ROOT / "reports" / "summary" / "runs", runs)
    unit = _drawn("summary", 0.05, SEED)["summary-static"][1]
    key = unit.tasks[0].key
    f = next(p for p in (runs / "summary-static" / committed.ESTIMATORS_DIR).glob("*.parquet") if key in set(pq.read_table(p, columns=["key"]).column("key").to_pylist()))
    df = pq.read_table(f).to_pandas()
    row = df.index[df["key"] == key][0]
    df.loc[row, "heading_err_deg"] += np.float32(0.01) * df.loc[row, "heading_sigma_deg"]  # 1 % of its σ
    f.write_bytes(committed._parquet(df))
    res = audit.audit("summary", 0.05, seed=SEED, runs_dir=runs, jobs=2)
    # the altered row, and nothing else: its error and the NEES derived from it
    assert [d.split(": ")[0] for d in res.differences] == [f"summary-static/{df.loc[row, 'estimator']} point {{}} seed {unit.seed_index} t = {df.loc[row, 't_s']:g} s (run {key}) {c}" for c in ("heading_err_deg", "nees")]
    # the command: exit 1, the seed and the row on its last line
    import northbench.compare.audit as mod

    real = mod.audit
    monkeypatch.setattr(mod, "audit", lambda *a, **k: real(*a, **{**k, "runs_dir": runs}))
    assert main(["report", "summary", "--audit", "0.05", "--audit-seed", str(SEED), "-j", "2"]) == 1
    last = capsys.readouterr().out.strip().splitlines()[-1]
    assert f"seed {SEED}" in last and key in last


def test_a_bad_fraction_is_one_line(capsys):
    assert main(["report", "summary", "--audit", "0"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "--audit" in err


@pytest.mark.slow
@pytest.mark.parametrize("name", ["summary"])
def test_the_committed_report_passes_its_audit(name):
    res = audit.audit(name, 0.05, seed=SEED, jobs=2)
    assert res.runs >= 0.05 * res.planned and not res.differences, res.differences[:5]
