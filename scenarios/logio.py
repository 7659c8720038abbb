"""IMU log reader and writer (CSV or Parquet) with strict validation.

Format
------
A table with columns ``time`` (s), ``gyro_x``, ``gyro_y``, ``gyro_z`` (rad/s) and ``accel_x``,
``accel_y``, ``accel_z`` (m/s², specific force: a static FRD accelerometer reads ≈ [0, 0, −9.8]).
The format is chosen by the extension: ``.csv`` or ``.parquet`` / ``.pq`` (case-insensitive).
Extra columns are ignored. A sensor column that is entirely empty/NaN is an *absent* axis: it stays
NaN in the record and is flagged False in ``gyro_axes`` / ``accel_axes``. Row k holds the mean rate /
specific force over (t_{k−1}, t_k] (see ``scenarios.record``); with ``increments=True`` the columns
hold delta-angles (rad) / delta-velocities (m/s) over the same interval instead.

Body frame: FRD (x forward, y right, z down) unless ``frame`` says otherwise; ``RFU`` (x right,
y forward, z up) and ``FLU`` (x forward, y left, z up) are converted to FRD on reading and back on
writing. Both conversions are their own inverse.

Errors
------
Bad input raises :class:`LogError` (a ``ValueError``) with a one-line message
``"<path>: <what is wrong>; <what was expected>"`` that names the column and/or the data row
(1-based, header excluded; blank CSV lines are not counted) and the time value where useful.
Nothing but ``LogError`` escapes ``read_log`` for a bad file (argument type errors aside).

Writing is atomic (temporary file in the target directory, then ``os.replace``); the helpers
:func:`atomic_write_text` / :func:`atomic_write_bytes` use the same pattern for sidecar files.
"""

from __future__ import annotations

import contextlib
import math
import os
import stat
import tempfile
import warnings
from typing import Any, Callable, Iterator

import numpy as np
import pandas as pd

from . import plausibility as plaus
from .earth import OMEGA_IE
from .record import ImuRecord
from .units import DEG, G0

__all__ = [
    "LogError",
    "LogWarning",
    "WriteError",
    "read_log",
    "write_log",
    "atomic_write_text",
    "atomic_write_bytes",
    "COLUMNS",
    "GYRO_COLUMNS",
    "ACCEL_COLUMNS",
    "FRAMES",
    "log_format",
]

TIME_COLUMN = "time"
GYRO_COLUMNS = ("gyro_x", "gyro_y", "gyro_z")
ACCEL_COLUMNS = ("accel_x", "accel_y", "accel_z")
COLUMNS = (TIME_COLUMN,) + GYRO_COLUMNS + ACCEL_COLUMNS

# frame name → (axis permutation, signs): v_FRD = v_frame[:, perm] * signs. Each map is an involution,
# so the same (perm, signs) also takes FRD back to the frame.
FRAMES: dict[str, tuple[tuple[int, int, int], tuple[float, float, float]]] = {
    "FRD": ((0, 1, 2), (1.0, 1.0, 1.0)),
    "RFU": ((1, 0, 2), (1.0, 1.0, -1.0)),
    "FLU": ((0, 1, 2), (1.0, -1.0, -1.0)),
}

_EXTENSIONS = {".csv": "csv", ".parquet": "parquet", ".pq": "parquet"}
_GYRO_UNITS = {"rad/s": 1.0, "deg/s": DEG}

# validation limits
GAP_FACTOR = 5.0  # an interval longer than this × the median period is a gap
BURST_FACTOR = 0.5  # an interval shorter than this × the median period is a burst
DEG_S_MEDIAN_RATE = 2.0  # rad/s: median |ω| above this looks like deg/s
STATIC_SPREAD = 2e-3  # rad/s: median |ω − mean ω| below this counts as nearly static
EARTH_RATE_AS_DEG_S = OMEGA_IE / DEG  # Earth rate written in deg/s but read as rad/s (≈ 4.18e-3)
EARTH_RATE_BAND = (0.8, 1.25)
G_UNITS_BAND = (0.8, 1.25)  # median |f| in this band looks like units of g
ACCEL_BAND = (7.8, 11.8)  # m/s²: plausible median |f| (of window means)
MAGNITUDE_WINDOW_S = 0.5  # s: the window over which |f| is averaged before the band is checked

_PANDAS_MAJOR_MINOR = tuple(int(p) for p in pd.__version__.split(".")[:2] if p.isdigit())
# pandas ≥ 3.1 parses every float with a correctly rounded converter and deprecates float_precision;
# before that, "round_trip" is needed for a bit-exact CSV round trip.
_CSV_FLOAT_KW = {} if _PANDAS_MAJOR_MINOR >= (3, 1) else {"float_precision": "round_trip"}


class LogError(ValueError):
    """An IMU log cannot be read or written; the one-line message names the file, column and row."""


class LogWarning(UserWarning):
    """An IMU log is readable but unusual (see ``scenarios.plausibility``); one-line message."""


# --------------------------------------------------------------------------------------------------
# small helpers


def _one_line(s: str) -> str:
    return " ".join(str(s).replace("\r", " ").replace("\n", " ").split())


def _fail(path, msg: str) -> LogError:
    return LogError(_one_line(f"{os.fspath(path)}: {msg}"))


def _t(x: float) -> str:
    """A time value, exactly (shortest repr)."""
    return repr(float(x))


def _exc(e: BaseException) -> str:
    text = _one_line(str(e))
    return f"{type(e).__name__}: {text[:200] + '…' if len(text) > 200 else text}"


def _names(cols, limit: int = 20) -> str:
    cols = list(cols)
    shown = ", ".join(repr(str(c))[:60] for c in cols[:limit])
    if len(cols) > limit:
        shown += f", … ({len(cols) - limit} more)"
    return shown or "none"


def log_format(path) -> str:
    """'csv' or 'parquet' from the file extension; LogError otherwise."""
    ext = os.path.splitext(os.fspath(path))[1].lower()
    try:
        return _EXTENSIONS[ext]
    except KeyError:
        what = f"unsupported extension {ext!r}" if ext else "no file extension"
        raise _fail(path, f"{what}; expected .csv, .parquet or .pq") from None


def _frame(path, frame) -> tuple[str, tuple[int, int, int], np.ndarray]:
    if not isinstance(frame, str) or frame.upper() not in FRAMES:
        raise _fail(path, f"unknown body frame {frame!r}; expected one of {', '.join(FRAMES)} (case-insensitive)")
    name = frame.upper()
    perm, signs = FRAMES[name]
    return name, perm, np.asarray(signs)


def _convert_frame(v: np.ndarray, axes, perm, signs):
    """Apply the (involutive) axis map: works FRAME → FRD and FRD → FRAME."""
    return v[:, list(perm)] * signs, tuple(bool(axes[p]) for p in perm)


def _periods(time: np.ndarray) -> np.ndarray:
    """dt_k = t_k − t_{k−1}; dt_0 = median period (row 0 covers the interval before t_0)."""
    d = np.diff(time)
    return np.concatenate([[np.median(d)], d])


# --------------------------------------------------------------------------------------------------
# atomic writes

_UMASK = os.umask(0o022)
os.umask(_UMASK)


class WriteError(OSError):
    """An OSError on writing whose one-line message names the target file, not the temporary file."""

    def __str__(self) -> str:
        return str(self.args[1]) if len(self.args) > 1 else super().__str__()


def _target_error(e: OSError, path: str, directory: str) -> WriteError:
    why = e.strerror or type(e).__name__
    if not os.path.isdir(directory):
        fix = f"the directory {directory} does not exist; create it or choose another output path"
    elif isinstance(e, PermissionError):
        fix = f"the directory {directory} is not writable; choose another output path"
    else:
        fix = "expected a writable output path"
    return WriteError(e.errno, _one_line(f"{path}: cannot write ({why}); {fix}"))


@contextlib.contextmanager
def _atomic_open(path, mode: str = "wb", **open_kw) -> Iterator[Any]:
    """Yield a file object on a temporary file next to ``path``; on success fsync and os.replace it
    onto ``path``; on any exception remove the temporary file and leave ``path`` untouched."""
    path = os.fspath(path)
    directory = os.path.dirname(os.path.abspath(path))
    try:
        fd, tmp = tempfile.mkstemp(dir=directory, prefix="." + os.path.basename(path) + ".", suffix=".tmp")
    except OSError as e:
        raise _target_error(e, path, directory) from None
    try:
        try:
            f = os.fdopen(fd, mode, **open_kw)
        except BaseException:
            os.close(fd)
            raise
        with f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        try:
            perms = stat.S_IMODE(os.stat(path).st_mode)
        except OSError:
            perms = 0o666 & ~_UMASK
        os.chmod(tmp, perms)
        os.replace(tmp, path)
    except BaseException as e:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if isinstance(e, OSError) and tmp in (e.filename, e.filename2):
            raise _target_error(e, path, directory) from None
        raise
    with contextlib.suppress(OSError):  # make the rename durable (best effort)
        dfd = os.open(directory, os.O_RDONLY)
        try:
            os.fsync(dfd)
        finally:
            os.close(dfd)


def atomic_write_bytes(path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (temp file in the same directory, then os.replace)."""
    with _atomic_open(path, "wb") as f:
        f.write(data)


def atomic_write_text(path, text: str, encoding: str = "utf-8") -> None:
    """Write ``text`` to ``path`` atomically; no newline translation."""
    with _atomic_open(path, "w", encoding=encoding, newline="") as f:
        f.write(text)


# --------------------------------------------------------------------------------------------------
# reading


def _read_table(path, fmt: str) -> tuple[list[str], Callable[[str], pd.Series], int]:
    """Parse the file; return (header names, column getter, number of rows). Any parser failure is
    a LogError."""
    what = "CSV" if fmt == "csv" else "Parquet"
    try:
        if fmt == "csv":
            try:
                head = pd.read_csv(path, header=None, nrows=1, dtype=str, keep_default_na=False, na_filter=False)
            except pd.errors.EmptyDataError:
                raise _fail(path, "empty file, no samples; expected a header line and at least 2 data rows") from None
            raw = [str(c) for c in head.iloc[0].tolist()] if len(head) else []
            names = [c.strip() for c in raw]
            _check_duplicates(path, names)
            if not any(c in COLUMNS for c in names):
                return names, None, 0  # reported as missing columns
            with warnings.catch_warnings():
                # rows with more fields than the header: refuse rather than drop data or shift columns
                warnings.simplefilter("error", pd.errors.ParserWarning)
                df = pd.read_csv(path, header=0, index_col=False, low_memory=False, **_CSV_FLOAT_KW)
            index = {s: i for i, s in enumerate(names)}
            if len(df.columns) != len(names):  # pragma: no cover - defensive
                raise _fail(path, f"header has {len(names)} fields but {len(df.columns)} columns were parsed; expected a rectangular table")

            def get(name: str) -> pd.Series:
                return df.iloc[:, index[name]]

            return names, get, len(df)
        import pyarrow.parquet as pq

        table = pq.read_table(path)
        names = [str(c).strip() for c in table.column_names]
        _check_duplicates(path, names)
        index = {s: i for i, s in enumerate(names)}

        def get(name: str) -> pd.Series:
            return table.column(index[name]).to_pandas()

        return names, get, table.num_rows
    except LogError:
        raise
    except UnicodeError as e:
        raise _fail(path, f"not a readable {what} table (not UTF-8 text: {_exc(e)}); expected a {what} file") from None
    except MemoryError:
        raise
    except Exception as e:  # pandas ParserError, pyarrow ArrowInvalid, OSError, …
        raise _fail(path, f"not a readable {what} table ({_exc(e)}); expected a {what} file") from None


def _check_duplicates(path, names) -> None:
    seen = set()
    for c in names:
        if c in COLUMNS:
            if c in seen:
                raise _fail(path, f"column {c!r} appears more than once; expected each of {', '.join(COLUMNS)} once")
            seen.add(c)


def _to_float(s: pd.Series) -> tuple[np.ndarray | None, int | None]:
    """(values, None) or (None, index of the first non-numeric entry)."""
    dt = s.dtype
    if pd.api.types.is_bool_dtype(dt):
        return None, 0
    if pd.api.types.is_numeric_dtype(dt) and not pd.api.types.is_complex_dtype(dt):
        with np.errstate(all="ignore"):
            return s.to_numpy(dtype=float, na_value=np.nan), None
    if not (pd.api.types.is_object_dtype(dt) or pd.api.types.is_string_dtype(dt) or isinstance(dt, pd.CategoricalDtype)):
        return None, 0  # datetime, timedelta, interval, complex, …
    missing = s.isna().to_numpy(dtype=bool)
    obj = s.astype(object).where(~missing, np.nan)
    if pd.api.types.infer_dtype(obj, skipna=True) == "boolean":
        return None, int(np.flatnonzero(~missing)[0]) if (~missing).any() else 0
    coerced = pd.to_numeric(obj, errors="coerce")
    if not pd.api.types.is_numeric_dtype(coerced.dtype) or pd.api.types.is_complex_dtype(coerced.dtype):
        return None, 0
    with np.errstate(all="ignore"):
        vals = coerced.to_numpy(dtype=float, na_value=np.nan)
    cand = np.flatnonzero(np.isnan(vals) & ~missing)
    if cand.size:
        # text spelling NaN ('nan', 'NaN', …) is a legitimate empty entry; anything else is not a number
        token = pd.Series(obj.to_numpy()[cand], dtype=object).astype(str).str.strip().str.lower().isin(_NAN_TOKENS)
        bad = cand[~token.to_numpy(dtype=bool)]
        if bad.size:
            return None, int(bad[0])
    return vals, None


_NAN_TOKENS = ("nan", "-nan", "+nan", "")


def _row(k: int, time: np.ndarray | None = None) -> str:
    s = f"data row {k + 1}"
    if time is not None and 0 <= k < time.size and math.isfinite(time[k]):
        s += f" (t={_t(time[k])} s)"
    return s


def read_log(
    path,
    *,
    frame: str | None = None,
    increments: bool = False,
    gyro_units: str = "rad/s",
    time_units: str | None = None,
    allow_long: bool = False,
    on_warning: Callable[[str], None] | None = None,
) -> ImuRecord:
    """Read and validate an IMU log; return an FRD ``ImuRecord`` in s, rad/s and m/s².

    frame: body frame of the file ("FRD", "RFU" or "FLU", case-insensitive); None: FRD, not stated
        (gravity contradicting it is then refused rather than warned on).
    increments: the sensor columns hold delta-angles (rad) / delta-velocities (m/s) over
        (t_{k−1}, t_k]; they are divided by dt_k (row 0: the median period).
    gyro_units: "rad/s" (default) or "deg/s" (converted; the deg/s plausibility check is skipped).
    time_units: unit of the time column, "s", "ms", "us" or "ns"; None (default) means seconds, with
        the suspicion that it may not be (see ``scenarios.plausibility``).
    allow_long: accept a record longer than ``plausibility.LONG_RECORD_S``.
    on_warning: called with each one-line warning (merely unusual data); default ``warnings.warn``
        with :class:`LogWarning`.
    Raises LogError (one-line message naming file, column, row) for anything wrong, including data
    that contradict the stated units, increments or frame.
    """
    spath = os.fspath(path)
    if not os.path.exists(spath):
        raise _fail(spath, "file not found; expected an IMU log (.csv, .parquet or .pq)")
    if not os.path.isfile(spath):
        what = "a directory" if os.path.isdir(spath) else "not a regular file"
        raise _fail(spath, f"{what}, not a regular file; expected an IMU log (.csv, .parquet or .pq)")
    fmt = log_format(spath)
    frame_explicit = frame is not None
    fname, perm, signs = _frame(spath, "FRD" if frame is None else frame)
    units = gyro_units.strip().lower() if isinstance(gyro_units, str) else gyro_units
    if units not in _GYRO_UNITS:
        raise _fail(spath, f"unknown gyro_units {gyro_units!r}; expected 'rad/s' or 'deg/s'")
    tunits = time_units.strip().lower() if isinstance(time_units, str) else time_units
    if tunits is not None and tunits not in plaus.TIME_UNITS:
        raise _fail(spath, f"unknown time units {time_units!r}; expected one of s, ms, us, ns")
    tscale = plaus.TIME_UNITS[tunits] if tunits is not None else 1.0

    def warn(msg: str) -> None:
        line = _one_line(f"{spath}: {msg}")
        if on_warning is None:
            warnings.warn(line, LogWarning, stacklevel=3)
        else:
            on_warning(line)

    # a multi-gigabyte file with a wrong time unit or days of data is refused from its first and last
    # rows, before it is parsed
    pre = _prescan(spath, fmt)
    if pre is not None:
        p_period, p_duration = pre[0] * tscale, pre[1] * tscale
        for f in plaus.check_sampling(p_period, p_duration, time_units=tunits, allow_long=allow_long):
            if f.level == "error":
                raise _fail(spath, f.message)

    names, get, n = _read_table(spath, fmt)

    missing = [c for c in COLUMNS if c not in names]
    if missing:
        hint = ""
        lower = {c.lower(): c for c in names}
        near = [f"{lower[m]!r} for {m!r}" for m in missing if m in lower]
        if near:
            hint = f" (column names are case-sensitive: found {', '.join(near)})"
        elif len(names) == 1 and any(ch in names[0] for ch in ";\t|"):
            hint = " (the file does not look comma-separated)"
        raise _fail(
            spath,
            f"missing required column(s) {_names(missing)}; found columns {_names(names)}{hint}; "
            f"expected {', '.join(COLUMNS)}",
        )
    if n == 0:
        raise _fail(spath, "no samples (header only); expected at least 2 data rows")
    if n < 2:
        raise _fail(spath, f"only {n} sample; expected at least 2 data rows")

    # ---- columns → float, with the first bad row named
    data: dict[str, np.ndarray] = {}
    time = None
    for c in COLUMNS:
        try:
            series = get(c)
        except MemoryError:
            raise
        except Exception as e:
            raise _fail(spath, f"column {c!r} cannot be read ({_exc(e)}); expected numbers") from None
        vals, bad = _to_float(series)
        if vals is None:
            try:
                x = series.iloc[bad]
                shown = repr(x.item() if isinstance(x, np.generic) else x)[:40]
            except Exception:  # pragma: no cover - display only
                shown = "?"
            raise _fail(spath, f"column {c!r} {_row(bad, time)}: non-numeric value {shown}; expected a number")
        inf = np.isinf(vals)
        if inf.any():
            k = int(np.flatnonzero(inf)[0])
            raise _fail(spath, f"column {c!r} {_row(k, time)}: value {float(vals[k])!r}; expected a finite number")
        nan = np.isnan(vals)
        if c == TIME_COLUMN:
            if nan.all():
                raise _fail(spath, "column 'time' is empty; expected a time in s in every row")
            if nan.any():
                k = int(np.flatnonzero(nan)[0])
                raise _fail(spath, f"column 'time' {_row(k)}: empty/NaN; expected a time in s in every row")
            time = vals * tscale if tscale != 1.0 else vals
        elif nan.any() and not nan.all():
            k = int(np.flatnonzero(nan)[0])
            raise _fail(
                spath,
                f"column {c!r} {_row(k, time)}: empty/NaN in a column that is not entirely empty; "
                "expected a number in every row (or an entirely empty column for an absent axis)",
            )
        data[c] = vals

    # ---- time: strictly increasing, near-uniform
    with np.errstate(all="ignore"):
        d = np.diff(time)
    nonpos = ~(d > 0)
    if nonpos.any():
        k = int(np.flatnonzero(nonpos)[0])
        kind = "duplicated time" if d[k] == 0 else "time goes backwards"
        raise _fail(
            spath,
            f"column 'time' data row {k + 2}: t={_t(time[k + 1])} s after t={_t(time[k])} s at data row {k + 1} "
            f"({kind}); expected strictly increasing time",
        )
    if not np.isfinite(d).all():
        k = int(np.flatnonzero(~np.isfinite(d))[0])
        raise _fail(spath, f"column 'time' data row {k + 2}: interval overflows; expected times in s")
    dt = float(np.median(d))
    gap = d > GAP_FACTOR * dt
    if gap.any():
        k = int(np.flatnonzero(gap)[0])
        raise _fail(
            spath,
            f"column 'time' data row {k + 2} (t={_t(time[k + 1])} s): gap of {d[k]:.6g} s after t={_t(time[k])} s, "
            f"{d[k] / dt:.3g} × the median sample period {dt:.6g} s (limit {GAP_FACTOR:g}×); "
            "split the log or fill the gap",
        )
    burst = d < BURST_FACTOR * dt
    if burst.any():
        k = int(np.flatnonzero(burst)[0])
        raise _fail(
            spath,
            f"column 'time' data row {k + 2} (t={_t(time[k + 1])} s): interval {d[k]:.6g} s after t={_t(time[k])} s "
            f"is {d[k] / dt:.3g} × the median sample period {dt:.6g} s (limit {BURST_FACTOR:g}×); "
            "irregular sampling (burst); expected near-uniform sampling",
        )

    duration = float(time[-1] - time[0])
    found = plaus.check_sampling(dt, duration, time_units=tunits, allow_long=allow_long)
    for f in found:
        if f.level == "error":
            raise _fail(spath, f.message)

    gyro = np.column_stack([data[c] for c in GYRO_COLUMNS])
    accel = np.column_stack([data[c] for c in ACCEL_COLUMNS])
    gyro_axes = tuple(bool(np.isfinite(gyro[0, i])) for i in range(3))
    accel_axes = tuple(bool(np.isfinite(accel[0, i])) for i in range(3))
    if not any(gyro_axes):
        raise _fail(spath, f"columns {', '.join(GYRO_COLUMNS)} are all empty; expected at least one gyro axis")
    raw_accel = accel

    # ---- to mean rates, rad/s, FRD
    with np.errstate(all="ignore"):
        if increments:
            per = _periods(time)[:, None]
            gyro = gyro / per
            accel = accel / per
        if units != "rad/s":
            gyro = gyro * _GYRO_UNITS[units]
        gyro, gyro_axes = _convert_frame(gyro, gyro_axes, perm, signs)
        accel, accel_axes = _convert_frame(accel, accel_axes, perm, signs)

        # ---- plausibility of units
        acc_cols = ", ".join(ACCEL_COLUMNS)
        fmed = float("nan")
        if any(accel_axes):
            ap = np.where(np.asarray(accel_axes), accel, 0.0)
            # |mean f| over windows of ~MAGNITUDE_WINDOW_S: vibration averages out, gravity does not
            dt_med = float(np.median(np.diff(time))) if time.size > 1 else 1.0
            m = int(max(1, min(ap.shape[0] // 10, round(MAGNITUDE_WINDOW_S / dt_med) if dt_med > 0 else 1)))
            k = ap.shape[0] // m
            fmed = float(np.median(np.linalg.norm(ap[: k * m].reshape(k, m, 3).mean(axis=1), axis=1)))
        accel_ok = not any(accel_axes) or ACCEL_BAND[0] <= fmed <= ACCEL_BAND[1]
        far = (
            f"columns {acc_cols}: accelerometer magnitude {fmed:.4g} m/s² far from g ≈ 9.8 m/s² "
            f"(expected specific force in m/s², median |f| within [{ACCEL_BAND[0]:g}, {ACCEL_BAND[1]:g}])"
        )
        # accelerometer first: rates read as increments (or the reverse) are off by the sample rate, which
        # would otherwise be reported as a gyro unit problem
        if not accel_ok:
            alt = ""
            if increments and ACCEL_BAND[0] <= fmed * dt <= ACCEL_BAND[1]:
                alt = "the columns look like mean rates / specific force, not increments: drop --increments (increments=False)"
            elif not increments and ACCEL_BAND[0] <= fmed / dt <= ACCEL_BAND[1]:
                alt = f"the columns look like delta-velocities / delta-angles over {dt:.4g} s: pass --increments (increments=True)"
            elif increments:
                for tu, sc in (("ms", 1e-3), ("us", 1e-6), ("ns", 1e-9)):
                    if tunits is None and ACCEL_BAND[0] <= fmed / sc <= ACCEL_BAND[1]:
                        alt = f"the increments fit a time column in {tu}: pass --time-units {tu}"
                        break
            if G_UNITS_BAND[0] <= fmed <= G_UNITS_BAND[1]:
                raise _fail(
                    spath,
                    f"columns {acc_cols}: median |f| = {fmed:.4g}; looks like units of g; multiply by {G0:g} "
                    "(expected specific force in m/s²)" + (f"; or {alt}" if alt else ""),
                )
            raise _fail(spath, far + (f"; {alt}" if alt else ""))

        gp = np.where(np.asarray(gyro_axes), gyro, 0.0)
        if units == "rad/s":
            gyro_cols = ", ".join(GYRO_COLUMNS)
            hint = "looks like deg/s; convert to rad/s or pass --gyro-units deg/s"
            med = float(np.median(np.linalg.norm(gp, axis=1)))
            if not med <= DEG_S_MEDIAN_RATE:
                raise _fail(spath, f"columns {gyro_cols}: median |ω| = {med:.4g} rad/s exceeds {DEG_S_MEDIAN_RATE:g} rad/s; {hint}")
            mean = gp.mean(axis=0)
            spread = float(np.median(np.linalg.norm(gp - mean, axis=1)))
            mean_mag = float(np.linalg.norm(mean))
            lo, hi = EARTH_RATE_BAND
            if spread < STATIC_SPREAD and lo * EARTH_RATE_AS_DEG_S <= mean_mag <= hi * EARTH_RATE_AS_DEG_S:
                raise _fail(
                    spath,
                    f"columns {gyro_cols}: nearly static record with |mean ω| = {mean_mag:.4g} rad/s "
                    f"≈ Earth rate in deg/s ({EARTH_RATE_AS_DEG_S:.4g}); {hint}",
                )

    # ---- frame: gravity's axis and sign against the frame claimed
    for f in plaus.check_frame(raw_accel, accel_axes, fname, FRAMES, explicit=frame_explicit):
        if f.level == "error":
            raise _fail(spath, f.message)
        found.append(f)
    found += plaus.check_gyro_noise(gyro, gyro_axes, dt, duration, accel=accel, accel_axes=accel_axes, time_units=tunits)
    for f in found:
        if f.level == "warning":
            warn(f.message)

    meta = {"source": spath, "frame": fname, "increments": bool(increments), "format": fmt, "gyro_units": units}
    if tunits is not None:
        meta["time_units"] = tunits
    return ImuRecord(time, gyro, accel, gyro_axes, accel_axes, meta)


PRESCAN_MIN_BYTES = 8 << 20  # smaller files are parsed whole in well under a second


def _prescan(path: str, fmt: str) -> tuple[float, float] | None:
    """(median period, duration) in the file's time unit from its first rows and last row, without
    parsing the whole file; None for a small file or anything unexpected (the full read judges)."""
    try:
        if os.path.getsize(path) < PRESCAN_MIN_BYTES:
            return None
        if fmt == "csv":
            head = pd.read_csv(path, nrows=2000, dtype=str, keep_default_na=False, skipinitialspace=True)
            cols = [str(c).strip() for c in head.columns]
            if TIME_COLUMN not in cols:
                return None
            j = cols.index(TIME_COLUMN)
            t = pd.to_numeric(head.iloc[:, j], errors="coerce").to_numpy(dtype=float)
            with open(path, "rb") as fh:
                fh.seek(max(0, os.path.getsize(path) - 65536))
                lines = [ln for ln in fh.read().decode("utf-8", "replace").splitlines() if ln.strip()]
            t_last = float(lines[-1].split(",")[j])
        else:
            import pyarrow.parquet as pq

            pf = pq.ParquetFile(path)
            names = [str(c).strip() for c in pf.schema_arrow.names]
            if TIME_COLUMN not in names:
                return None
            first = pf.read_row_group(0, columns=[pf.schema_arrow.names[names.index(TIME_COLUMN)]])
            t = first.column(0).to_numpy(zero_copy_only=False).astype(float)[:2000]
            last = pf.read_row_group(pf.num_row_groups - 1, columns=[pf.schema_arrow.names[names.index(TIME_COLUMN)]])
            t_last = float(last.column(0).to_numpy(zero_copy_only=False)[-1])
        d = np.diff(t)
        if t.size < 3 or not (np.isfinite(d).all() and (d > 0).all() and math.isfinite(t_last)) or not t_last > t[0]:
            return None
        return float(np.median(d)), float(t_last - t[0])
    except Exception:
        return None


# --------------------------------------------------------------------------------------------------
# writing


def _frame_for_write(record: ImuRecord, path, frame: str, increments: bool) -> pd.DataFrame:
    _, perm, signs = _frame(path, frame)
    time = np.asarray(record.time, dtype=float)
    gyro = np.asarray(record.gyro, dtype=float)
    accel = np.asarray(record.accel, dtype=float)
    n = time.size
    if time.ndim != 1 or gyro.shape != (n, 3) or accel.shape != (n, 3):
        raise _fail(path, f"record shapes time {time.shape}, gyro {gyro.shape}, accel {accel.shape}; expected (n,), (n, 3), (n, 3)")
    if len(record.gyro_axes) != 3 or len(record.accel_axes) != 3:
        raise _fail(path, f"record axes flags {record.gyro_axes}, {record.accel_axes}; expected three booleans each")
    g, g_axes = _convert_frame(gyro, record.gyro_axes, perm, signs)
    a, a_axes = _convert_frame(accel, record.accel_axes, perm, signs)
    if increments:
        if n < 2:
            raise _fail(path, f"increments need at least 2 samples, record has {n}")
        with np.errstate(all="ignore"):
            per = _periods(time)
        if not (np.isfinite(per).all() and (per > 0).all()):
            raise _fail(path, "increments need strictly increasing finite time; the record's time is not")
        g = g * per[:, None]
        a = a * per[:, None]
    g = np.where(np.asarray(g_axes), g, np.nan)
    a = np.where(np.asarray(a_axes), a, np.nan)
    cols = {TIME_COLUMN: time}
    cols.update({c: g[:, i] for i, c in enumerate(GYRO_COLUMNS)})
    cols.update({c: a[:, i] for i, c in enumerate(ACCEL_COLUMNS)})
    return pd.DataFrame(cols, columns=list(COLUMNS))


def _write_csv(df: pd.DataFrame, f) -> None:
    # float_format=None: pandas writes the shortest repr of each float64, so reading back is bit-exact.
    df.to_csv(f, index=False, na_rep="", float_format=None, lineterminator="\n")


def _write_parquet(df: pd.DataFrame, f) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    arrays = []
    for c in COLUMNS:
        v = df[c].to_numpy(dtype=float)
        absent = c != TIME_COLUMN and bool(np.isnan(v).all())
        arrays.append(pa.array(v, type=pa.float64(), mask=np.full(v.size, absent)))  # absent axis → nulls
    pq.write_table(pa.Table.from_arrays(arrays, names=list(COLUMNS)), f)


def write_log(record: ImuRecord, path, *, frame: str = "FRD", increments: bool = False) -> None:
    """Write ``record`` (FRD, rad/s, m/s²) to ``path`` (.csv / .parquet / .pq) atomically.

    frame: body frame to write ("FRD", "RFU", "FLU"). increments: write delta-angles / delta-velocities
    (rate × dt_k, row 0 uses the median period). Absent axes are written empty (CSV: empty field;
    Parquet: null). Columns: time, gyro_x, gyro_y, gyro_z, accel_x, accel_y, accel_z; no comment lines.
    Bad arguments raise LogError; I/O failures propagate as OSError. On any failure an existing file at
    ``path`` is left untouched and no temporary file remains.
    """
    spath = os.fspath(path)
    fmt = log_format(spath)
    df = _frame_for_write(record, spath, frame, increments)
    if fmt == "csv":
        with _atomic_open(spath, "w", encoding="utf-8", newline="") as f:
            _write_csv(df, f)
    else:
        with _atomic_open(spath, "wb") as f:
            _write_parquet(df, f)
