"""IMU log reader (CSV or Parquet, the format of scenarios.logformat) with strict validation.

``read_log`` returns an FRD ``ImuRecord`` in s, rad/s and m/s². Bad input raises :class:`LogError` (a
``ValueError``) with a one-line message ``"<path>: <what is wrong>; <what was expected>"`` that names
the column and/or the data row (1-based, header excluded; blank CSV lines are not counted) and the time
value where useful. Nothing but ``LogError`` escapes ``read_log`` for a bad file (argument type errors
aside). The file is parsed by scenarios.logparse. The writer (scenarios.logwrite) and the atomic writes
(scenarios.atomic) are importable from here too: ``write_log``, ``atomic_write_text``,
``atomic_write_bytes``, ``WriteError``.
"""

from __future__ import annotations

import math
import os
import warnings
from dataclasses import dataclass
from typing import Callable

import numpy as np

from . import atomic
from . import plausibility as plaus
from .atomic import WriteError, _one_line, atomic_write_bytes
from .earth import OMEGA_IE
from .logformat import (
    ACCEL_COLUMNS,
    COLUMNS,
    FRAMES,
    GYRO_COLUMNS,
    TIME_COLUMN,
    LogError,
    _convert_frame,
    _fail,
    _frame,
    _periods,
    log_format,
)
from .logparse import _exc, _prescan, _read_table, _to_float
from .median import median
from .record import ImuRecord
from .units import DEG, G0

# WriteError, atomic_write_bytes, write_log and the format's names are re-exported from their modules
__all__ = [
    "LogError",
    "LogWarning",
    "WriteError",
    "read_log",
    "write_log",  # noqa: F822 - resolved lazily by __getattr__ (the writer imports pandas)
    "atomic_write_text",
    "atomic_write_bytes",
    "COLUMNS",
    "GYRO_COLUMNS",
    "ACCEL_COLUMNS",
    "FRAMES",
    "log_format",
]


def __getattr__(name: str):
    # the writer imports pandas: only when asked for, so that reading a plain CSV does not
    if name == "write_log":
        from .logwrite import write_log

        return write_log
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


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


def median_window_magnitude(f: np.ndarray, m: int) -> float:
    """Median over windows of ``m`` samples of |window mean| of (n, 3) vectors (the trailing part of a
    window is left out): vibration averages out of a window, gravity does not."""
    k = f.shape[0] // m
    return median(np.linalg.norm(f[: k * m].reshape(k, m, 3).mean(axis=1), axis=1))


class LogWarning(UserWarning):
    """An IMU log is readable but unusual (see ``scenarios.plausibility``); one-line message."""


# --------------------------------------------------------------------------------------------------
# small helpers


def _t(x: float) -> str:
    """A time value, exactly (shortest repr)."""
    return repr(float(x))


def _names(cols, limit: int = 20) -> str:
    cols = list(cols)
    shown = ", ".join(repr(str(c))[:60] for c in cols[:limit])
    if len(cols) > limit:
        shown += f", … ({len(cols) - limit} more)"
    return shown or "none"


def atomic_write_text(path, text: str, encoding: str = "utf-8") -> None:
    """Write ``text`` to ``path`` atomically; no newline translation (``scenarios.atomic``). Defined here,
    not re-exported: scenarios.noisefile imports it from here, and the code fingerprint follows a name to
    the module defining it; it leaves this module out, not scenarios.atomic."""
    atomic.atomic_write_text(path, text, encoding)


# --------------------------------------------------------------------------------------------------
# reading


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
    opts = _options(spath, frame=frame, increments=increments, gyro_units=gyro_units, time_units=time_units, allow_long=allow_long)
    tunits, tscale = opts.tunits, opts.tscale
    warn = _warner(spath, on_warning, stacklevel=4)

    # a multi-gigabyte file with a wrong time unit or days of data is refused from its first and last
    # rows, before it is parsed
    pre = _prescan(spath, fmt)
    if pre is not None:
        p_period, p_duration = pre[0] * tscale, pre[1] * tscale
        for f in plaus.check_sampling(p_period, p_duration, time_units=tunits, allow_long=allow_long):
            if f.level == "error":
                raise _fail(spath, f.message)

    names, get, n = _read_table(spath, fmt)
    return _check_table(spath, names, get, n, opts, warn, fmt)


@dataclass(frozen=True)
class _Options:
    """The reading options of ``read_log``, checked: frame map, gyro and time units."""

    frame: str  # FRD, RFU or FLU
    perm: tuple[int, int, int]
    signs: np.ndarray
    frame_explicit: bool
    increments: bool
    units: str  # gyro units, "rad/s" or "deg/s"
    tunits: str | None
    tscale: float  # seconds per unit of the time column
    allow_long: bool


def _options(spath, *, frame, increments, gyro_units, time_units, allow_long) -> _Options:
    """The options checked (LogError naming ``spath`` for an unknown frame or unit)."""
    frame_explicit = frame is not None
    fname, perm, signs = _frame(spath, "FRD" if frame is None else frame)
    units = gyro_units.strip().lower() if isinstance(gyro_units, str) else gyro_units
    if units not in _GYRO_UNITS:
        raise _fail(spath, f"unknown gyro_units {gyro_units!r}; expected 'rad/s' or 'deg/s'")
    tunits = time_units.strip().lower() if isinstance(time_units, str) else time_units
    if tunits is not None and tunits not in plaus.TIME_UNITS:
        raise _fail(spath, f"unknown time units {time_units!r}; expected one of s, ms, us, ns")
    tscale = plaus.TIME_UNITS[tunits] if tunits is not None else 1.0
    return _Options(fname, perm, signs, frame_explicit, bool(increments), units, tunits, tscale, bool(allow_long))


def _warner(spath, on_warning, stacklevel: int) -> Callable[[str], None]:
    """The warning callback: ``on_warning`` with the one-line message prefixed by ``spath``, or
    ``warnings.warn`` (LogWarning) pointing ``stacklevel`` frames up from itself."""

    def warn(msg: str) -> None:
        line = _one_line(f"{spath}: {msg}")
        if on_warning is None:
            warnings.warn(line, LogWarning, stacklevel=stacklevel)
        else:
            on_warning(line)

    return warn


def _rates_frd(gyro, accel, gyro_axes, accel_axes, per, opts: _Options):
    """The file's sensor columns (file frame, file units) → mean rates in rad/s and m/s², FRD:
    divided by the periods ``per`` (n,) when they are increments, deg/s converted, axes mapped.
    Returns (gyro, accel, gyro_axes, accel_axes). Elementwise: a slice of the rows gives the same
    bits as the whole."""
    with np.errstate(all="ignore"):
        if opts.increments:
            per = np.asarray(per)[:, None]
            gyro = gyro / per
            accel = accel / per
        if opts.units != "rad/s":
            gyro = gyro * _GYRO_UNITS[opts.units]
        gyro, gyro_axes = _convert_frame(gyro, gyro_axes, opts.perm, opts.signs)
        accel, accel_axes = _convert_frame(accel, accel_axes, opts.perm, opts.signs)
    return gyro, accel, gyro_axes, accel_axes


def _check_table(spath, names, get, n, opts: _Options, warn, fmt: str) -> ImuRecord:
    """The column-level part of ``read_log``, shared with scenarios.logstream (its warm-up window):
    the parsed table (header ``names``, column getter ``get``, ``n`` rows) checked and converted to
    an FRD ``ImuRecord``: required columns, numbers, NaN rules, time, units, frame, plausibility
    (warnings through ``warn``). LogError messages are prefixed by ``spath``."""
    fname, units, increments = opts.frame, opts.units, opts.increments
    tunits, tscale, allow_long, frame_explicit = opts.tunits, opts.tscale, opts.allow_long, opts.frame_explicit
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
    dt = median(d)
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
    gyro, accel, gyro_axes, accel_axes = _rates_frd(gyro, accel, gyro_axes, accel_axes, _periods(time) if increments else None, opts)
    with np.errstate(all="ignore"):
        # ---- plausibility of units
        acc_cols = ", ".join(ACCEL_COLUMNS)
        fmed = float("nan")
        if any(accel_axes):
            ap = np.where(np.asarray(accel_axes), accel, 0.0)
            # |mean f| over windows of ~MAGNITUDE_WINDOW_S: vibration averages out, gravity does not
            dt_med = median(np.diff(time)) if time.size > 1 else 1.0
            m = int(max(1, min(ap.shape[0] // 10, round(MAGNITUDE_WINDOW_S / dt_med) if dt_med > 0 else 1)))
            fmed = median_window_magnitude(ap, m)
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
            med = median(np.linalg.norm(gp, axis=1))
            if not med <= DEG_S_MEDIAN_RATE:
                raise _fail(spath, f"columns {gyro_cols}: median |ω| = {med:.4g} rad/s exceeds {DEG_S_MEDIAN_RATE:g} rad/s; {hint}")
            mean = gp.mean(axis=0)
            spread = median(np.linalg.norm(gp - mean, axis=1))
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
