"""How far a re-render moved a report's committed rows: the same runs, made by two versions of the code.

    python benchmarks/rows_moved.py OLD_RUNS_DIR NEW_RUNS_DIR [--renamed OLD_CAMPAIGN=NEW_CAMPAIGN ...]

Both directories hold a report's committed runs (``reports/NAME/runs``: one Parquet file per campaign),
for example a copy taken before ``northbench report NAME`` and the directory after it. Rows are
matched by run (campaign, point, estimator label, seed index, evaluation time). For every matched row
whose code identity differs (a recomputed row), it prints the change of the initial heading in units of
the old row's σ (|Δψ₀|/σ, wrapped), the relative change of that σ and of the bound the row is judged
against, per estimator label. ``--renamed`` matches the rows of a campaign that now has another name
(configurations moved into a campaign with the same records). It also
prints the estimator time of those runs in both versions, and the rows that carry an error in either
version. A speed change that keeps the algorithm should move rows by rounding only; a row that moves
by more is shown with its truth error, so it can be explained.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd

KEY = ["campaign", "point", "estimator", "seed_index", "t_s"]
COLUMNS = KEY + ["estimator_name", "code", "error", "wall_time_s", "initial_heading_est_deg", "initial_heading_sigma_deg", "initial_heading_err_deg", "bound_initial_deg"]


def _load(d: Path) -> pd.DataFrame:
    files = sorted(d.glob("*.parquet"))
    if not files:
        raise SystemExit(f"{d}: no committed runs (*.parquet)")
    return pd.concat([pd.read_parquet(f, columns=COLUMNS) for f in files], ignore_index=True)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("old", type=Path)
    p.add_argument("new", type=Path)
    p.add_argument("--above", type=float, default=0.01, help="list rows that moved by more than this many σ")
    p.add_argument("--renamed", action="append", default=[], metavar="OLD=NEW", help="a campaign of the old runs that has another name in the new")
    a = p.parse_args(argv)
    old, new = _load(a.old), _load(a.new)
    renamed = dict(r.split("=", 1) for r in a.renamed)
    old["campaign"] = old["campaign"].replace(renamed)
    for name, df in (("old", old), ("new", new)):
        bad = df[df.error.fillna("") != ""]
        if len(bad):
            print(f"{name}: {len(bad)} row(s) with an error: " + "; ".join(f"{k}: {v}" for k, v in bad.groupby("estimator").error.first().items()))
    m = old.merge(new, on=KEY, suffixes=("_old", "_new"))
    print(f"rows: old {len(old)}, new {len(new)}, matched {len(m)}")
    m = m[m.code_old != m.code_new]
    if m.empty:
        print("no recomputed rows")
        return 0
    dpsi = ((m.initial_heading_est_deg_new - m.initial_heading_est_deg_old) + 180.0) % 360.0 - 180.0
    m = m.assign(
        moved=np.abs(dpsi) / m.initial_heading_sigma_deg_old,
        dsigma=np.abs(m.initial_heading_sigma_deg_new / m.initial_heading_sigma_deg_old - 1.0),
        dbound=np.abs(m.bound_initial_deg_new / m.bound_initial_deg_old - 1.0),
    )
    print(f"{'estimator':<28} {'rows':>7} {'median':>9} {'p99':>9} {'max':>9} {'>' + format(a.above, 'g') + 'σ':>7} {'max |Δσ|/σ':>11} {'max |Δb|/b':>12} {'CPU-s old':>10} {'new':>8}")
    runs = ["campaign", "point", "seed_index"]
    for label, g in m.groupby("estimator"):
        d = g.moved[np.isfinite(g.moved)]
        t_old = g.groupby(runs).wall_time_s_old.max().sum()
        t_new = g.groupby(runs).wall_time_s_new.max().sum()
        stats = (np.median(d), np.quantile(d, 0.99), d.max()) if len(d) else (np.nan,) * 3
        db = g.dbound[np.isfinite(g.dbound)]
        print(f"{label:<28} {len(g):>7} {stats[0]:>9.2e} {stats[1]:>9.2e} {stats[2]:>9.2e} {int((d > a.above).sum()):>7} {g.dsigma.max():>11.2e} {(db.max() if len(db) else np.nan):>12.2e} {t_old:>10.0f} {t_new:>8.0f}")
    far = m[m.moved > a.above]
    if len(far):
        print(f"rows moved by more than {a.above:g}σ (initial-heading error old → new, deg):")
        for _, r in far.iterrows():
            print(f"  {r.campaign} {r.point} {r.estimator} seed {r.seed_index} t {r.t_s:g} s: {r.moved:.3g}σ, error {r.initial_heading_err_deg_old:.4g} → {r.initial_heading_err_deg_new:.4g}, σ {r.initial_heading_sigma_deg_old:.3g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
