"""Where the paper report's time goes, from its committed runs: estimator time per run of each curve,
as rendered, and projected to 500 runs per point on every curve.

    python benchmarks/paper_cost.py

Reads ``reports/paper/runs/*.parquet`` (each run's ``wall_time_s`` at its last evaluation time: the time
its estimator took on the machine and day that computed it, with the report's two workers busy) and
the run counts of reports/paper.toml. Scenario generation and bounds (~0.05 s a run) come on top.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from northbench.compare.report import load_spec

ROOT = Path(__file__).resolve().parent.parent
TARGET_RUNS = 500


def main() -> int:
    spec = load_spec(ROOT / "reports" / "paper.toml")
    rows = []
    for cid in spec.campaigns:
        camp = spec.campaign(cid, "full")
        f = ROOT / "reports" / "paper" / "runs" / f"{camp.name}.parquet"
        df = pd.read_parquet(f, columns=["key", "estimator", "wall_time_s"])
        per_run = df.groupby(["estimator", "key"])["wall_time_s"].max().groupby("estimator").agg(["mean", "count", "sum"])
        points = len(camp.points)
        for label, r in per_run.iterrows():
            rows.append((label, r["mean"], int(r["count"]), float(r["sum"]), points * TARGET_RUNS * r["mean"]))
    out = pd.DataFrame(rows, columns=["curve", "s_per_run", "runs", "cpu_s", f"cpu_s_at_{TARGET_RUNS}"]).sort_values(f"cpu_s_at_{TARGET_RUNS}", ascending=False)
    tot, tot500 = out["cpu_s"].sum(), out[f"cpu_s_at_{TARGET_RUNS}"].sum()
    out["share_at_500"] = out[f"cpu_s_at_{TARGET_RUNS}"] / tot500
    print(out.to_string(index=False, float_format=lambda v: f"{v:.3g}"))
    print(f"total: {tot:.0f} CPU-s as specified ({out['runs'].sum()} runs), {tot500:.0f} CPU-s at {TARGET_RUNS} runs per point everywhere ({tot500 / 2 / 60:.0f} min on 2 cores)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
