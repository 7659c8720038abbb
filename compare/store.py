"""The results store: one Parquet file per run under ``RESULTS/<campaign>/<key>.parquet``.

A *run* is one estimator configuration on one scenario realisation (grid point × seed); its file holds
one row per evaluation time. The file name is the run's content key (compare.campaign: a hash of
everything that determines the numbers), so a rerun computes only the keys that have no file, and a
campaign interrupted at any moment — even by SIGKILL — resumes where it stopped.

Writes are atomic (scenarios.atomic): the table goes to a hidden temporary file in the same directory,
is flushed and fsync'ed, then ``os.replace``'d onto its final name; a reader never sees a half-written
file. Left-over temporaries of a killed writer (``.<file>.<random>.<pid>.tmp``, or ``.<key>.<pid>.tmp``
of earlier versions) are removed by the next ``scan``. A file that cannot be read (truncated,
corrupted, or not holding its own key) is reported with a warning (``StoreWarning``), renamed to
``<key>.parquet.corrupt`` and its run recomputed. Files of keys the
campaign no longer has (its configuration changed, or an estimator's version or defaults did) are
renamed to ``<key>.parquet.stale`` when the campaign is run, so ``load`` and any ``*.parquet`` glob see
exactly the current runs; they are renamed back, not recomputed, if that configuration returns.

Compaction (``northbench store compact``, ``ResultsStore.compact``) merges a campaign's run files into
one ``compacted.pq`` in its directory (read in one go instead of a file per run); runs computed later
go to files of their own again, so a compacted campaign still resumes, and the next compaction merges
them. Stale rows in it are not served: only the keys a campaign asks for are read.

Schema (one row per run × evaluation time; angles in degrees, biases in °/h):

column                           type      meaning
campaign                         string    campaign name
point                            string    JSON (sorted keys) of this grid point's values, "{}" without a grid
estimator                        string    estimator label (the ``label`` key; default the registry name)
seed_index                       int64     run index within the point, 0 .. runs−1
t_s                              float64   evaluation time, s from the record start
key                              string    the run's content key (= file name)
<grid key> …                     any       one column per grid key with this point's value (lists as JSON)
run_id                           string    the run's identity without the code (compare.campaign)
estimator_name                   string    registry name
estimator_version                string    the estimator class's ``version``
estimator_family                 string    its declared family: smoother, filter or analytic
params                           string    JSON of the resolved hyper-parameters (defaults filled in)
code                             string    JSON of the source fingerprints of the code that made it (compare.fingerprint; provenance, not keyed)
initial_heading_error_deg        float64   aid scale e (NaN: no aid; compare.aiding)
aid_distribution                 string    the aid's draw: normal N(0, e²), uniform U(−e, e), fixed ±e ("": none)
aid_sigma_deg                    float64   the σ declared to the estimator with the aid
aid_draw_sigma_deg               float64   the σ of the draw (e, e/√3, e): what the aided bound uses
aid_heading_deg                  float64   the initial heading handed to the estimator, NaN: none
scenario                         string    JSON of the full scenario spec (scenarios.ScenarioSpec.to_dict)
seed                             string    JSON of the seed identity {root, spawn_key}
heading_true_deg                 float64   true heading at t_s
heading_est_deg                  float64   estimated heading at t_s
heading_err_deg                  float64   estimate − truth wrapped to (−180, 180]
heading_sigma_deg                float64   estimator's 1σ (inf: declared unobservable)
initial_heading_true_deg         float64   true heading at the first sample
initial_heading_est_deg          float64   estimated initial heading (as known at t_s)
initial_heading_err_deg          float64   wrapped error of the initial heading
initial_heading_sigma_deg        float64   its 1σ
crlb_heading_deg                 float64   Cramér–Rao bound (1σ) on the heading at t_s (inf: unobservable)
crlb_initial_heading_deg         float64   bound on the initial heading given the data up to t_s
crlb_initial_heading_aided_deg   float64   the same with the aid's draw as a Gaussian prior: (1/crlb² + 1/σ_draw²)^−½;
                                           = crlb without aiding. An aided estimator can beat the unaided bound.
crlb_initial_heading_known_rotation_deg    the bound when the relative rotation is known (a platform known not
                                 float64   to turn): for an estimator that assumes "static", else NaN
bound_initial_deg                float64   the bound this run is judged against (its aid, its assumptions)
bound_heading_deg                float64   the same for the heading at t_s
bound_kind                       string    unaided, aided, known-rotation or known-rotation+aided
nees, nees_initial               float64   err²/σ² (NaN when σ is not finite)
bias_err_deg_h_x/_y/_z           float64   estimated − true gyro bias at t_s (NaN for an absent axis)
bias_sigma_deg_h_x/_y/_z         float64   the estimator's 1σ on the bias
bias_remaining_pct               float64   100·|b̂_h − b_h|/|b_h| over the horizontal gyro axes (paper Fig. 5)
converged, converged_initial     bool      |err| ≤ 3σ and ≤ the campaign's threshold (current / initial)
failed                           bool      gross error: raised, non-finite, or |err| > 5 × the judged bound
                                           (initial or current heading; compare.metrics.judged_failure)
error                            string    the exception ("Type: message") when the estimator raised, else ""
wall_time_s                      float64   estimator wall time up to t_s (not deterministic)
real_time_factor                 float64   t_s / wall_time_s (not deterministic)


Provenance, written by the store: ``suite_version``, ``libraries`` (JSON of the Python and numerical
library versions) and ``kernels`` (JSON of the compiled kernels' source digests, compare.identity).

Only ``wall_time_s``, ``real_time_factor`` and the provenance vary between executions; every other
column is a deterministic function of the key (on one machine; compare.lock says how far another
machine's rounding moves them).
"""

from __future__ import annotations

import os
import re
import warnings
from pathlib import Path

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

DEFAULT_RESULTS = "results"
COMPACTED = "compacted.pq"  # a campaign's compacted runs (``northbench store compact``)
SUFFIX = ".parquet"
STALE = ".stale"
_TMP_RE = re.compile(r"^\..+\.\d+\.tmp$")  # a writer's temporary file, its pid before ".tmp" (scenarios.atomic)
NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")

# (column, arrow type) for the fixed columns, in file order; grid columns are inserted after "key"
LEAD_COLUMNS = [
    ("campaign", pa.string()),
    ("point", pa.string()),
    ("estimator", pa.string()),
    ("seed_index", pa.int64()),
    ("t_s", pa.float64()),
    ("key", pa.string()),
]
TAIL_COLUMNS = [
    ("run_id", pa.string()),
    ("estimator_name", pa.string()),
    ("estimator_version", pa.string()),
    ("estimator_family", pa.string()),
    ("params", pa.string()),
    ("code", pa.string()),
    ("initial_heading_error_deg", pa.float64()),
    ("aid_distribution", pa.string()),
    ("aid_sigma_deg", pa.float64()),
    ("aid_draw_sigma_deg", pa.float64()),
    ("aid_heading_deg", pa.float64()),
    ("scenario", pa.string()),
    ("seed", pa.string()),
    ("heading_true_deg", pa.float64()),
    ("heading_est_deg", pa.float64()),
    ("heading_err_deg", pa.float64()),
    ("heading_sigma_deg", pa.float64()),
    ("initial_heading_true_deg", pa.float64()),
    ("initial_heading_est_deg", pa.float64()),
    ("initial_heading_err_deg", pa.float64()),
    ("initial_heading_sigma_deg", pa.float64()),
    ("crlb_heading_deg", pa.float64()),
    ("crlb_initial_heading_deg", pa.float64()),
    ("crlb_initial_heading_aided_deg", pa.float64()),
    ("crlb_initial_heading_known_rotation_deg", pa.float64()),
    ("bound_initial_deg", pa.float64()),
    ("bound_heading_deg", pa.float64()),
    ("bound_kind", pa.string()),
    ("nees", pa.float64()),
    ("nees_initial", pa.float64()),
    ("bias_err_deg_h_x", pa.float64()),
    ("bias_err_deg_h_y", pa.float64()),
    ("bias_err_deg_h_z", pa.float64()),
    ("bias_sigma_deg_h_x", pa.float64()),
    ("bias_sigma_deg_h_y", pa.float64()),
    ("bias_sigma_deg_h_z", pa.float64()),
    ("bias_remaining_pct", pa.float64()),
    ("converged", pa.bool_()),
    ("converged_initial", pa.bool_()),
    ("failed", pa.bool_()),
    ("error", pa.string()),
    ("wall_time_s", pa.float64()),
    ("real_time_factor", pa.float64()),
]
# provenance, written by the store (not by the row builder, so not part of a row's code fingerprint):
# the suite version that computed the row. Rows written before the column existed were all made by 0.1.0.
PROVENANCE_COLUMNS = [("suite_version", pa.string()), ("libraries", pa.string()), ("kernels", pa.string())]
LEGACY_VERSION = "0.1.0"
FIXED_COLUMNS = [c for c, _ in LEAD_COLUMNS + TAIL_COLUMNS + PROVENANCE_COLUMNS]
TIMING_COLUMNS = ("wall_time_s", "real_time_factor")
NOT_REPRODUCED = TIMING_COLUMNS + tuple(c for c, _ in PROVENANCE_COLUMNS) + ("code",)  # columns a recomputation need not reproduce


class StoreWarning(UserWarning):
    """A results file was unreadable and will be recomputed."""


def _arrow_table(columns: dict, grid_keys=()) -> pa.Table:
    """An Arrow table with the fixed schema (grid columns, typed by inference, after ``key``)."""
    fields, arrays = [], []
    for name, typ in LEAD_COLUMNS:
        fields.append(pa.field(name, typ))
        arrays.append(pa.array(columns[name], type=typ))
    for g in grid_keys:
        arr = pa.array(columns[g])
        if arr.type == pa.null():
            arr = arr.cast(pa.string())
        fields.append(pa.field(g, arr.type))
        arrays.append(arr)
    for name, typ in TAIL_COLUMNS:
        fields.append(pa.field(name, typ))
        arrays.append(pa.array(columns[name], type=typ))
    from .identity import kernels, libraries
    from .version import suite_version

    n = len(columns["key"])
    for name, value in (("suite_version", suite_version), ("libraries", libraries), ("kernels", kernels)):
        fields.append(pa.field(name, pa.string()))
        arrays.append(pa.array(columns.get(name) or [value()] * n, type=pa.string()))
    return pa.Table.from_arrays(arrays, schema=pa.schema(fields))


def _with_provenance(df: pd.DataFrame) -> pd.DataFrame:
    """Rows read back: a file written before the provenance column existed was written by 0.1.0."""
    if "suite_version" not in df.columns:
        df["suite_version"] = LEGACY_VERSION
    elif df["suite_version"].isna().any():
        df["suite_version"] = df["suite_version"].fillna(LEGACY_VERSION)
    for c in ("libraries", "kernels"):  # rows written before these were recorded: unknown
        df[c] = df[c].fillna("") if c in df.columns else ""
    return df


class ResultsStore:
    """The files of one campaign under ``root/<campaign>/``."""

    def __init__(self, root=None, campaign: str = "default"):
        if not NAME_RE.match(campaign):
            raise ValueError(f"campaign name {campaign!r}: expected letters, digits, '.', '_' or '-'")
        self.root = Path(root if root is not None else DEFAULT_RESULTS)
        self.campaign = campaign
        self.dir = self.root / campaign
        self.retired: list[str] = []  # files the last scan retired (renamed to *.stale)
        self._written: dict[str, pa.Table] = {}  # the tables this object wrote, by key: load reads them from here

    def path(self, key: str) -> Path:
        return self.dir / f"{key}{SUFFIX}"

    # --- writing -------------------------------------------------------------------------------
    def write(self, key: str, columns: dict, grid_keys=()) -> Path:
        """Write one run's rows atomically (temp file in the same directory, fsync, os.replace)."""
        import io

        from northbench.scenarios.atomic import atomic_write_bytes

        table = _arrow_table(columns, grid_keys)
        self.dir.mkdir(parents=True, exist_ok=True)
        final = self.path(key)
        buf = io.BytesIO()
        pq.write_table(table, buf, compression="zstd")
        atomic_write_bytes(final, buf.getvalue())
        self._written[key] = table
        return final

    # --- reading -------------------------------------------------------------------------------
    def read(self, key: str) -> pd.DataFrame:
        """The rows of one run; raises if the file is missing or unreadable."""
        p = self.path(key)
        table = pq.read_table(p)
        _check_table(table, key, p)
        return table.to_pandas()

    def scan(self, keys=None, retire: bool = False) -> set[str]:
        """Keys with a valid file (all of them, or those among ``keys``).

        Removes left-over temporary files; a file that cannot be read is renamed to
        ``*.parquet.corrupt`` with a StoreWarning so that its run is recomputed. With ``retire`` (and
        ``keys``), files of other keys — runs of an earlier configuration of the campaign, or of an
        estimator version since replaced — are renamed to ``<key>.parquet.stale``, so the directory's
        ``*.parquet`` files are exactly the campaign's current runs; a wanted key whose file was
        retired earlier is renamed back instead of recomputed.
        """
        self.retired = []
        if not self.dir.is_dir():
            return set()
        wanted = None if keys is None else set(keys)
        done: set[str] = set()
        for entry in os.scandir(self.dir):
            name = entry.name
            if _TMP_RE.match(name):
                _remove_stale_tmp(entry.path)
                continue
            revive = False
            if name.endswith(SUFFIX + STALE):
                key = name[: -len(SUFFIX + STALE)]
                if wanted is None or key not in wanted or os.path.exists(self.path(key)):
                    continue
                revive = True
            elif name.endswith(SUFFIX):
                key = name[: -len(SUFFIX)]
            else:
                continue
            if wanted is not None and key not in wanted:
                if retire:
                    try:
                        os.replace(entry.path, entry.path + STALE)
                        self.retired.append(entry.path + STALE)
                    except OSError:
                        pass
                continue
            try:
                table = pq.read_table(entry.path)
                _check_table(table, key, entry.path)
            except Exception as e:  # truncated, corrupted, foreign
                bad = str(self.path(key)) + ".corrupt"
                try:
                    os.replace(entry.path, bad)
                except OSError:
                    pass
                warnings.warn(f"{entry.path}: unreadable results file ({' '.join(str(e).split())[:160]}); moved to {Path(bad).name}, its run will be recomputed", StoreWarning, stacklevel=2)
                continue
            if revive:
                os.replace(entry.path, self.path(key))
            done.add(key)
        compacted = _compacted_keys(self.dir / COMPACTED)
        done |= compacted if wanted is None else compacted & wanted
        return done

    def compact(self) -> tuple[int, int]:
        """Merge the campaign's run files into one compacted file; → (runs in it, files merged).

        The compacted file is written atomically before the files it replaces are removed: a compaction
        killed half way leaves both, and the rows of a key are then read from its own file.
        Resumability is kept: new runs go to files of their own, and the next compaction merges them.
        """
        files = sorted(self.dir.glob(f"*{SUFFIX}")) if self.dir.is_dir() else []
        new = _load_dir(self.dir)
        if not len(new):
            return len(_compacted_keys(self.dir / COMPACTED)), 0
        old = read_committed(self.dir / COMPACTED)
        both = pd.concat([old[~old["key"].isin(set(new["key"]))], new], ignore_index=True) if len(old) else new
        write_compacted(both, self.dir / COMPACTED)
        for f in files:
            try:
                f.unlink()
            except OSError:
                pass
        return both["key"].nunique(), len(files)

    def retired_run_ids(self, run_ids, keys_now=None) -> set[str]:
        """The run identities among ``run_ids`` held by the files the last ``scan`` retired, and by
        compacted rows whose key is not among ``keys_now``: rows of those runs under an earlier declared version (or
        an earlier configuration), which the campaign now recomputes. Only what the last scan retired
        is read (files retired by an earlier, interrupted run are recomputed but not counted): the
        cost follows what changed, not the store's history."""
        if not self.dir.is_dir():
            return set()
        wanted, found = set(run_ids), set()
        comp = self.dir / COMPACTED
        if comp.is_file() and keys_now is not None:
            try:
                t = pq.read_table(comp, columns=["key", "run_id"]).to_pandas()
                found.update(x for x in t.loc[~t["key"].isin(set(keys_now)), "run_id"].unique() if x in wanted)
            except Exception:
                pass
        for path in self.retired:
            try:
                col = pq.read_table(path, columns=["run_id"]).column("run_id")
                found.update(x for x in col.unique().to_pylist() if x in wanted)
            except Exception:  # a file of an older schema (no run_id) or unreadable: not counted
                continue
        return found

    def load(self, keys=None) -> pd.DataFrame:
        """The campaign's rows (all of them, or those of ``keys``): its run files and its compacted file;
        a run this object wrote is taken from memory, not read back (the same table as its file's)."""
        files = _load_dir(self.dir, keys, self._written)
        comp = read_committed(self.dir / COMPACTED, keys)
        if not len(comp):
            return files
        comp = comp[~comp["key"].isin(set(files["key"]))] if len(files) else comp
        df = pd.concat([comp, files], ignore_index=True) if len(files) else comp
        return df.sort_values(["campaign", "point", "estimator", "seed_index", "t_s"], kind="stable").reset_index(drop=True)


def _check_table(table: pa.Table, key: str, path) -> None:
    if table.num_rows < 1:
        raise ValueError(f"{path}: no rows")
    missing = [c for c in ("key", "t_s", "estimator") if c not in table.column_names]
    if missing:
        raise ValueError(f"{path}: missing columns {missing}")
    keys = set(table.column("key").to_pylist())
    if keys != {key}:
        raise ValueError(f"{path}: holds keys {sorted(keys)[:3]}, not its own {key}")


def _compacted_keys(path: Path) -> set[str]:
    if not path.is_file():
        return set()
    try:
        return set(pq.read_table(path, columns=["key"]).column("key").unique().to_pylist())
    except Exception as e:
        warnings.warn(f"{path}: unreadable compacted runs ignored ({' '.join(str(e).split())[:160]}); their runs will be recomputed", StoreWarning, stacklevel=3)
        return set()


def _remove_stale_tmp(path: str) -> None:
    """Remove a writer's temp file unless that writer (pid in the name) is still alive."""
    try:
        pid = int(path.rsplit(".", 2)[-2])
    except ValueError:
        pid = -1
    if pid > 0 and pid != os.getpid():
        try:
            os.kill(pid, 0)
            return  # a live process may still be writing it
        except (ProcessLookupError, PermissionError):
            pass
    try:
        os.unlink(path)
    except OSError:
        pass


MERGE_EVERY = 256


def _load_dir(d: Path, keys=None, written=None) -> pd.DataFrame:
    """One campaign's rows. Files are gathered as Arrow tables and merged every ``MERGE_EVERY`` files
    (one small DataFrame per file cost ~45 KB each: 140 MB transiently for 3000 runs). ``written``: key →
    the table just written to that key's file, used instead of reading the file (~4 ms a file)."""
    written = written or {}
    if not d.is_dir():
        return pd.DataFrame(columns=FIXED_COLUMNS)
    wanted = None if keys is None else set(keys)
    merged: list[pa.Table] = []  # one table (one chunk) per MERGE_EVERY files
    tables: list[pa.Table] = []
    for p in sorted(d.glob(f"*{SUFFIX}")):
        key = p.name[: -len(SUFFIX)]
        if wanted is not None and key not in wanted:
            continue
        try:
            t = written.get(key)
            if t is None:
                t = pq.read_table(p)
                _check_table(t, key, p)
        except Exception as e:
            warnings.warn(f"{p}: unreadable results file skipped ({' '.join(str(e).split())[:160]})", StoreWarning, stacklevel=3)
            continue
        tables.append(t)
        if len(tables) >= MERGE_EVERY:
            merged.append(pa.concat_tables(tables, promote_options="permissive").combine_chunks())
            tables = []
    merged += tables
    if not merged:
        return pd.DataFrame(columns=FIXED_COLUMNS)
    df = _with_provenance(pa.concat_tables(merged, promote_options="permissive").to_pandas())
    return df.sort_values(["campaign", "point", "estimator", "seed_index", "t_s"], kind="stable").reset_index(drop=True)


# --- committed runs: one compacted Parquet per campaign, beside the report that uses it --------------
def write_compacted(df: pd.DataFrame, path) -> Path:
    """Write a campaign's rows as one Parquet file, atomically (sorted, zstd, dictionary-encoded)."""
    import io

    from northbench.scenarios.atomic import atomic_write_bytes

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    df = df.sort_values(["point", "estimator", "seed_index", "t_s"], kind="stable").reset_index(drop=True)
    buf = io.BytesIO()
    pq.write_table(pa.Table.from_pandas(df, preserve_index=False), buf, compression="zstd", use_dictionary=True)
    atomic_write_bytes(path, buf.getvalue())
    return path


def read_committed(path, keys=None) -> pd.DataFrame:
    """Rows of a compacted campaign file whose key is among ``keys`` (all when None); empty if absent.

    Rows whose key the campaign no longer has (an earlier declared version, another configuration) are not served.
    """
    path = Path(path)
    if not path.is_file():
        return pd.DataFrame(columns=FIXED_COLUMNS)
    try:
        t = pq.read_table(path)
    except Exception as e:
        warnings.warn(f"{path}: unreadable committed runs skipped ({' '.join(str(e).split())[:160]})", StoreWarning, stacklevel=2)
        return pd.DataFrame(columns=FIXED_COLUMNS)
    df = _with_provenance(t.to_pandas())
    if keys is not None:
        df = df[df["key"].isin(set(keys))]
    return df.reset_index(drop=True)


def load(results_dir=None, campaign: str | None = None) -> pd.DataFrame:
    """All rows under ``results_dir`` (default ./results), or one campaign's, as one DataFrame.

    Rows are sorted by campaign, point, estimator, seed_index, t_s. Unreadable files are skipped with
    a StoreWarning (the next ``northbench run`` recomputes them).
    """
    root = Path(results_dir if results_dir is not None else DEFAULT_RESULTS)
    if campaign is not None:
        return ResultsStore(root, campaign).load()
    if not root.is_dir():
        return pd.DataFrame(columns=FIXED_COLUMNS)
    frames = [f for f in (ResultsStore(root, d.name).load() for d in sorted(root.iterdir()) if d.is_dir() and NAME_RE.match(d.name)) if len(f)]
    if not frames:
        return pd.DataFrame(columns=FIXED_COLUMNS)
    df = pd.concat(frames, ignore_index=True)
    return df.sort_values(["campaign", "point", "estimator", "seed_index", "t_s"], kind="stable").reset_index(drop=True)
