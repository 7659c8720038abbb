"""A report's committed runs: the lean form of a campaign's rows that renders and verifies the report.

The local results store (compare.store) keeps every column of every run. A report commits less, in a
layout that changes only where behaviour changed:

``runs/CAMPAIGN/estimators/LABEL.parquet``  one file per estimator configuration of the campaign: the
    run identity (key, point, seed, estimator, aid, bound kind, error text), the estimator's outputs
    the reports read (``VALUE_COLUMNS``, as float32: errors and σ to seven significant digits), the
    flags (converged, failed) and the provenance (suite version, source fingerprints, library
    versions, kernel digests);
``runs/CAMPAIGN/scenario.parquet``  the generator-and-bound layer, once per (point, seed, time): the
    unaided bound and the known-rotation bound (float32);
``runs/timings.csv``  the estimators' mean wall time and median real-time factor per campaign, point,
    estimator and time: timings are not behaviour, so they live beside the rows, not in them.

Everything else a renderer reads is derived on reading by the formulas the row builder uses (NEES,
the bound each run is judged by). ``view`` gives a renderer the same frame whether its rows were
computed now, read from the local store or read from the committed files, so a render from committed
runs and one from fresh runs are the same document. Files are written deterministically (sorted rows,
no pandas metadata, fixed encodings), and a file whose rows did not change is not rewritten: its bytes
stay as committed, and so does its blob in history.
"""

from __future__ import annotations

import io
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from .metrics import judged_bounds_deg, nees
from .store import FIXED_COLUMNS, PROVENANCE_COLUMNS, TIMING_COLUMNS

ESTIMATORS_DIR = "estimators"
SCENARIO_FILE = "scenario.parquet"
TIMINGS_FILE = "timings.csv"

UNIT_KEYS = ("point", "seed_index", "t_s")
RUN_COLUMNS = (
    "campaign", "point", "estimator", "seed_index", "t_s", "key",
    "estimator_name", "estimator_version", "estimator_family", "params", "scenario",
    "initial_heading_error_deg", "aid_distribution", "aid_sigma_deg", "aid_draw_sigma_deg", "bound_kind", "error",
)  # fmt: skip
VALUE_COLUMNS = ("heading_err_deg", "heading_sigma_deg", "initial_heading_err_deg", "initial_heading_sigma_deg", "bias_err_deg_h_z", "bias_remaining_pct")
FLAG_COLUMNS = ("converged", "converged_initial", "failed")
PROVENANCE = tuple(c for c, _ in PROVENANCE_COLUMNS) + ("code",)
SCENARIO_VALUES = ("crlb_heading_deg", "crlb_initial_heading_deg", "known_rotation_initial_deg", "known_rotation_heading_deg")
DERIVED = ("nees", "nees_initial", "crlb_initial_heading_aided_deg", "crlb_initial_heading_known_rotation_deg", "bound_initial_deg", "bound_heading_deg")
TIMING_KEYS = ("campaign", "point", "estimator", "t_s")
_SAFE = re.compile(r"[^A-Za-z0-9._-]")


def grid_columns(df: pd.DataFrame) -> list[str]:
    """The grid columns of a campaign's rows (one per grid key, beside the fixed schema)."""
    known = set(FIXED_COLUMNS) | set(SCENARIO_VALUES) | set(DERIVED) | {"libraries", "kernels"}
    return [c for c in df.columns if c not in known]


def _float32(x) -> np.ndarray:
    return np.asarray(x, dtype=np.float64).astype(np.float32)


def lean(df: pd.DataFrame) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(runs, scenario layer) of a campaign's rows: the committed form, values rounded to float32."""
    grid = grid_columns(df)
    cols = [c for c in RUN_COLUMNS if c in df] + grid + [c for c in VALUE_COLUMNS + FLAG_COLUMNS + PROVENANCE if c in df]
    runs = df[cols].copy()
    for c in VALUE_COLUMNS:
        runs[c] = _float32(df[c]) if c in df else np.full(len(df), np.nan, dtype=np.float32)
    for c in FLAG_COLUMNS:
        runs[c] = df[c].astype(bool).to_numpy() if c in df else np.zeros(len(df), dtype=bool)
    for c in PROVENANCE:
        runs[c] = df[c].fillna("").astype(str).to_numpy() if c in df else ""
    runs = runs.sort_values(["estimator", "point", "seed_index", "t_s"], kind="stable").reset_index(drop=True)
    # the layer from any of a unit's rows (they share it); the known-rotation bound from the rows of an
    # estimator judged by it
    u = df[list(UNIT_KEYS) + ["crlb_heading_deg", "crlb_initial_heading_deg"]].drop_duplicates(list(UNIT_KEYS))
    static = df[df["bound_kind"].astype(str).str.startswith("known-rotation")]
    k = static[list(UNIT_KEYS) + ["crlb_initial_heading_known_rotation_deg", "bound_heading_deg"]].drop_duplicates(list(UNIT_KEYS))
    k = k.rename(columns={"crlb_initial_heading_known_rotation_deg": "known_rotation_initial_deg", "bound_heading_deg": "known_rotation_heading_deg"})
    u = u.merge(k, on=list(UNIT_KEYS), how="left")
    for c in SCENARIO_VALUES:
        u[c] = _float32(u[c])
    units = u.sort_values(list(UNIT_KEYS), kind="stable").reset_index(drop=True)
    return runs, units


def expand(runs: pd.DataFrame, units: pd.DataFrame, timings: pd.DataFrame | None = None) -> pd.DataFrame:
    """What a renderer reads: the committed columns (float64) with the scenario layer joined, the
    derived columns computed, and the timing columns from ``timings`` (NaN where it has none)."""
    df = runs.merge(units, on=list(UNIT_KEYS), how="left", validate="many_to_one")
    for c in VALUE_COLUMNS + SCENARIO_VALUES:
        df[c] = df[c].to_numpy(np.float64)
    kind = df["bound_kind"].astype(str)
    static = kind.str.startswith("known-rotation").to_numpy()
    draw = df["aid_draw_sigma_deg"].to_numpy(np.float64)
    c0, c1 = df["crlb_initial_heading_deg"].to_numpy(), df["crlb_heading_deg"].to_numpy()
    k0, k1 = df["known_rotation_initial_deg"].to_numpy(), df["known_rotation_heading_deg"].to_numpy()
    aided0, j0, j1 = judged_bounds_deg(c0, c1, k0, k1, static, draw)
    df["crlb_initial_heading_aided_deg"] = aided0
    df["crlb_initial_heading_known_rotation_deg"] = np.where(static, k0, np.nan)
    df["bound_initial_deg"] = j0
    df["bound_heading_deg"] = j1
    df["nees"] = nees(df["heading_err_deg"], df["heading_sigma_deg"])
    df["nees_initial"] = nees(df["initial_heading_err_deg"], df["initial_heading_sigma_deg"])
    if timings is not None and len(timings):
        t = timings[list(TIMING_KEYS) + list(TIMING_COLUMNS)]
        df = df.merge(t, on=list(TIMING_KEYS), how="left")
    else:
        for c in TIMING_COLUMNS:
            df[c] = np.nan
    return df.sort_values(["campaign", "point", "estimator", "seed_index", "t_s"], kind="stable").reset_index(drop=True)


def view(df: pd.DataFrame, timings: pd.DataFrame | None = None) -> pd.DataFrame:
    """A campaign's rows as a renderer sees them, from any source: ``expand(lean(df))``."""
    if not len(df):
        return df
    return expand(*lean(df), timings)


# --- timings -------------------------------------------------------------------------------------
def timings_of(df: pd.DataFrame) -> pd.DataFrame:
    """Mean wall time and median real-time factor per campaign, point, estimator and time, with the
    number of runs they are over (rows without timings — read from committed runs — left out)."""
    cols = list(TIMING_KEYS) + ["runs"] + list(TIMING_COLUMNS)
    if not len(df) or "wall_time_s" not in df:
        return pd.DataFrame(columns=cols)
    d = df[np.isfinite(df["wall_time_s"].to_numpy(np.float64))]
    if not len(d):
        return pd.DataFrame(columns=cols)
    g = d.groupby(list(TIMING_KEYS), sort=True)
    out = pd.DataFrame({"runs": g.size(), "wall_time_s": g["wall_time_s"].mean(), "real_time_factor": g["real_time_factor"].median()}).reset_index()
    return out[cols]


def merged_timings(old: pd.DataFrame, fresh: pd.DataFrame, kept: set) -> pd.DataFrame:
    """The timings a render commits: a (campaign, estimator) whose runs all come from the committed
    files (``kept``: those pairs) keeps its committed timings; the others take the fresh ones."""
    cols = list(TIMING_KEYS) + ["runs"] + list(TIMING_COLUMNS)
    pair = lambda d: list(zip(d["campaign"], d["estimator"]))  # noqa: E731
    a = old[[p in kept for p in pair(old)]] if len(old) else old
    b = fresh[[p not in kept for p in pair(fresh)]] if len(fresh) else fresh
    parts = [x for x in (a, b) if len(x)]
    if not parts:
        return pd.DataFrame(columns=cols)
    out = pd.concat(parts, ignore_index=True)[cols]
    out = out.sort_values(list(TIMING_KEYS), kind="stable").reset_index(drop=True)
    return _timings_from_csv(timings_csv(out))  # as the committed file reads back: a render from it is the same


def read_timings(runs_dir) -> pd.DataFrame:
    p = Path(runs_dir) / TIMINGS_FILE if runs_dir is not None else None
    if p is None or not p.is_file():
        return pd.DataFrame(columns=list(TIMING_KEYS) + ["runs"] + list(TIMING_COLUMNS))
    return _timings_from_csv(p.read_bytes())


def _timings_from_csv(data: bytes) -> pd.DataFrame:
    return pd.read_csv(io.BytesIO(data), dtype={"campaign": str, "point": str, "estimator": str, "t_s": float, "runs": int, "wall_time_s": float, "real_time_factor": float}, keep_default_na=False, na_values=[""])


def timings_csv(t: pd.DataFrame) -> bytes:
    """The timings file: times to six significant digits (the keys, t_s included, exact)."""
    t = t.copy()
    for c in TIMING_COLUMNS:
        t[c] = [f"{v:.6g}" for v in t[c].to_numpy(float)]
    return t.to_csv(index=False, lineterminator="\n").encode()


# --- files ---------------------------------------------------------------------------------------
def file_name(label: str) -> str:
    """The file of an estimator label (characters outside [A-Za-z0-9._-] as '_')."""
    return _SAFE.sub("_", label) + ".parquet"


def _parquet(df: pd.DataFrame) -> bytes:
    """Deterministic bytes: no pandas metadata, floats byte-stream-split, the rest dictionary-encoded."""
    table = pa.Table.from_pandas(df, preserve_index=False).replace_schema_metadata(None)
    floats = [f.name for f in table.schema if pa.types.is_floating(f.type)]
    others = [f.name for f in table.schema if not pa.types.is_floating(f.type)]
    buf = io.BytesIO()
    pq.write_table(table, buf, compression="zstd", compression_level=9, use_dictionary=others, use_byte_stream_split=floats, write_statistics=False)
    return buf.getvalue()


def _read_table(path: Path) -> pd.DataFrame:
    return pq.read_table(path).to_pandas()


def layout(campaign: str, labels) -> list[str]:
    """The committed files of a campaign, relative to ``runs/``."""
    return [f"{campaign}/{SCENARIO_FILE}"] + [f"{campaign}/{ESTIMATORS_DIR}/{file_name(lab)}" for lab in labels]


def write(stage_runs: Path, campaign: str, runs: pd.DataFrame, units: pd.DataFrame, previous: Path | None) -> list[str]:
    """Write a campaign's committed files under ``stage_runs`` (relative names returned). A file whose
    rows equal those of the same file under ``previous`` (the committed ``runs/``) keeps its bytes."""
    names = []
    parts = [(f"{campaign}/{SCENARIO_FILE}", units)]
    labels = sorted(runs["estimator"].unique())
    if len({file_name(lab) for lab in labels}) != len(labels):
        raise ValueError(f"campaign {campaign}: two estimator labels share a file name ({', '.join(labels)})")
    for lab in labels:
        parts.append((f"{campaign}/{ESTIMATORS_DIR}/{file_name(lab)}", runs[runs["estimator"] == lab].reset_index(drop=True)))
    from northbench.scenarios.atomic import atomic_write_bytes

    for name, part in parts:
        data = _parquet(part)
        old = Path(previous) / name if previous is not None else None
        if old is not None and old.is_file():
            prev = old.read_bytes()
            if prev != data and _same_rows(prev, part):
                data = prev  # the same rows written by another library version: keep the committed bytes
        target = Path(stage_runs) / name
        target.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_bytes(target, data)
        names.append(name)
    return names


def _same_rows(data: bytes, df: pd.DataFrame) -> bool:
    try:
        prev = pq.read_table(io.BytesIO(data)).to_pandas()
    except Exception:
        return False
    return list(prev.columns) == list(df.columns) and len(prev) == len(df) and prev.equals(df.reset_index(drop=True))


def read(runs_dir, campaign: str, keys=None) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(runs, scenario layer) of a campaign's committed files (the runs of ``keys`` only, if given);
    empty frames where it has none."""
    d = Path(runs_dir) / campaign if runs_dir is not None else None
    if d is None or not (d / SCENARIO_FILE).is_file():
        return pd.DataFrame(columns=list(RUN_COLUMNS)), pd.DataFrame(columns=list(UNIT_KEYS) + list(SCENARIO_VALUES))
    files = sorted((d / ESTIMATORS_DIR).glob("*.parquet"))
    runs = pd.concat([_read_table(f) for f in files], ignore_index=True) if files else pd.DataFrame(columns=list(RUN_COLUMNS))
    if keys is not None:
        runs = runs[runs["key"].isin(set(keys))].reset_index(drop=True)
    return runs, _read_table(d / SCENARIO_FILE)


def committed_keys(runs_dir, campaign: str) -> set[str]:
    d = Path(runs_dir) / campaign / ESTIMATORS_DIR if runs_dir is not None else None
    if d is None or not d.is_dir():
        return set()
    out: set[str] = set()
    for f in d.glob("*.parquet"):
        out.update(pq.read_table(f, columns=["key"]).column("key").unique().to_pylist())
    return out


def estimator_seconds(timings: pd.DataFrame) -> float:
    """Estimator time summed over the runs the timings are of (each run's time at its last evaluation)."""
    if not len(timings):
        return 0.0
    last = timings.sort_values("t_s").groupby(["campaign", "point", "estimator"]).tail(1)
    return float(np.nansum(last["runs"].to_numpy(float) * last["wall_time_s"].to_numpy(float)))
