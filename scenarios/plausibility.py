"""Plausibility of an IMU log: sample period, record length, noise, frame and Earth rate.

Pure functions on arrays (time in s, gyro in rad/s, specific force in m/s², FRD unless a frame is
named); each returns a list of :class:`Finding`. An ``"error"`` finding means the data cannot be what
the user said (wrong time units, wrong frame, increments as rates): the caller refuses the log with
the one-line message, which ends with the fix. A ``"warning"`` finding means merely unusual data; the
caller prints it and goes on. All checks are vectorised and cost a few passes over the arrays.

Thresholds and their physical reasons
-------------------------------------
- ``MIN_PERIOD_S`` / ``MAX_PERIOD_S``: IMUs output between ~1 Hz (block-averaged, or a slow data
  logger) and a few tens of kHz (the fastest MEMS output data rates are 32 kHz). A median period
  above 2 s (below 0.5 Hz) is no IMU rate: the time column is almost surely in ms/µs/ns, and the fix
  (``--time-units``) is named with the rate it would give. Stating ``time_units="s"`` explicitly
  says the slow rate is real; it is then a warning.
- ``COARSE_RATE_HZ``: below 5 Hz the data are legitimate (a static record's Earth-rate integral does
  not care) but coarse: a turning platform moves several degrees between samples, so it is warned,
  with the ms reading named when that would give a usual rate.
- ``LONG_RECORD_S``: gyrocompass alignments take minutes to hours; a record longer than one day is
  far more often a time column in ms (a 100-s log reads as 27.8 h) than a real record, and costs
  the estimators a bin per second of it; it needs ``allow_long``.
- ``ARW_WARN_RAD_RT_S`` (10 °/√h): the white noise implied by the sample-to-sample scatter at the
  stated period, σ·√dt. Real gyros span 0.002 (ring laser) to ~1 °/√h (consumer MEMS); at 10 °/√h a
  static gyrocompass at 45° latitude still has a heading 1σ near 1 rad after an hour, so such a
  value means a wrong period (a rate log's implied density scales with √(period)) or a log that
  cannot give a heading. It is judged on static windows only (the specific force turns by less
  than 1° within the window), since a coarsely sampled turning or tilting platform shows its motion
  in the scatter; it is only warned, since vibration also raises the scatter.
- Frame: a static or slowly moving unit's specific force points up (−g along the body's down
  axis). An axis is called vertical when it lies within 45° of the specific force in at least 90%
  of the samples: random tilt, slow tilt drift, vibration and vehicle accelerations leave the true
  vertical axis there; a platform tumbling through all attitudes has no such axis and is not judged.
  RFU and FLU differ by a 90° turn about z, which neither gravity nor the Earth rate can tell
  apart; the message names both.
- Earth rate (needs a gyro bias bound, e.g. from ``--grade``): every gyro triad on Earth, static or
  turning, measures at least the Earth rate less its bias, so a median window rate below half of
  (Ω − 5·|σ_bias|) cannot be rates in rad/s (increments read as rates, deg/s read as rad/s, ...).
  Rotation only adds to the magnitude, so this one-sided check holds on any motion; it is skipped
  when the bias bound is not small next to Ω.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .earth import OMEGA_IE
from .median import median
from .units import DEG, HOUR

__all__ = [
    "Finding",
    "TIME_UNITS",
    "time_unit_candidates",
    "check_sampling",
    "implied_gyro_arw",
    "check_gyro_noise",
    "vertical_axis",
    "check_frame",
    "check_earth_rate",
]

# unit name → seconds per unit
TIME_UNITS: dict[str, float] = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "µs": 1e-6, "ns": 1e-9}

MIN_PERIOD_S = 1.0 / 40000.0  # faster than any IMU's output rate (warning)
MAX_PERIOD_S = 2.0  # slower than any IMU's output rate (refusal unless time_units="s" is stated)
COARSE_RATE_HZ = 5.0  # below: legitimate but coarse (warning)
USUAL_RATE_HZ = (1.0, 40000.0)  # a candidate time unit must give a rate in this band
LONG_RECORD_S = 86400.0  # longer needs allow_long
MIN_RECORD_S = 1.0  # a time-unit reading that leaves less than this is no alignment record: not suggested
ARW_WARN_RAD_RT_S = 10.0 * DEG / np.sqrt(HOUR)
VERTICAL_COS = np.cos(np.radians(45.0))  # an axis within 45° of the specific force is "vertical"
VERTICAL_FRACTION = 0.9  # ... in at least this fraction of the samples
EARTH_RATE_BIAS_SIGMAS = 5.0
STATIC_TURN_RAD = np.radians(1.0)  # a window whose specific force turns less than this is static


@dataclass(frozen=True)
class Finding:
    """``level`` is "error" (refuse) or "warning"; ``message`` is one line ending with the fix."""

    level: str
    message: str


def _rate(hz: float) -> str:
    return f"{hz:.4g} Hz"


def _span(s: float) -> str:
    if s >= 2 * 86400:
        return f"{s / 86400:.3g} days"
    if s >= 2 * 3600:
        return f"{s / 3600:.3g} h"
    return f"{s:.4g} s"


def time_unit_candidates(period: float, duration: float | None = None) -> list[tuple[str, float]]:
    """(unit, rate in Hz) for each of ms, us, ns that would turn a median ``period`` read as seconds
    into a usual IMU rate (``USUAL_RATE_HZ``), nearest to 100 Hz first. A ``duration`` (as read, in
    the same unit as ``period``) drops candidates that would leave a record longer than
    ``LONG_RECORD_S`` or shorter than ``MIN_RECORD_S``."""
    out = []
    for unit in ("ms", "us", "ns"):
        scale = TIME_UNITS[unit]
        hz = 1.0 / (period * scale)
        if USUAL_RATE_HZ[0] <= hz <= USUAL_RATE_HZ[1] and (duration is None or MIN_RECORD_S <= duration * scale <= LONG_RECORD_S):
            out.append((unit, hz))
    return sorted(out, key=lambda c: abs(np.log(c[1] / 100.0)))


def _unit_hint(period: float, duration: float) -> str:
    cands = time_unit_candidates(period, duration)
    if not cands:
        return ""
    unit, hz = cands[0]
    return f"if the time column is in {unit}, pass --time-units {unit} ({_rate(hz)}, {_span(duration * TIME_UNITS[unit])})"


def check_sampling(period: float, duration: float, *, time_units: str | None = None, allow_long: bool = False) -> list[Finding]:
    """The median sample ``period`` and the record ``duration`` (both s, after any time-unit scaling).

    ``time_units``: None when the user did not say (seconds assumed, unit mistakes suspected); a unit
    name when stated explicitly (no unit hint then, and a slow rate is only warned).
    """
    out: list[Finding] = []
    stated = time_units is not None
    rate = 1.0 / period
    if period > MAX_PERIOD_S:
        hint = "" if stated else _unit_hint(period, duration)
        msg = (
            f"column 'time': median sample period {period:.6g} s ({_rate(rate)}) is slower than any IMU "
            f"output rate (expected a period ≤ {MAX_PERIOD_S:g} s, time in s)"
        )
        if stated:
            out.append(Finding("warning", msg + f"; accepted since --time-units {time_units} was given"))
        else:
            out.append(Finding("error", msg + "; " + (hint + ", or " if hint else "") + "pass --time-units s if the rate is real"))
            return out
    elif rate < COARSE_RATE_HZ:
        hint = "" if stated else _unit_hint(period, duration)
        out.append(
            Finding(
                "warning",
                f"column 'time': sample rate {_rate(rate)} is unusually low for an IMU (typical 50-2000 Hz): "
                "fine for a static record, coarse for a turning platform" + (f"; {hint}" if hint else ""),
            )
        )
    elif period < MIN_PERIOD_S:
        out.append(
            Finding(
                "warning",
                f"column 'time': sample rate {_rate(rate)} is faster than any IMU output rate "
                f"(≤ {_rate(1 / MIN_PERIOD_S)}); check that the time column is in seconds",
            )
        )
    if duration > LONG_RECORD_S and not allow_long:
        hint = "" if stated else _unit_hint(period, duration)
        out.append(
            Finding(
                "error",
                f"column 'time': the record spans {_span(duration)} ({duration:.6g} s at {_rate(rate)}); "
                f"alignment records are minutes to hours (limit {_span(LONG_RECORD_S)}); "
                + (f"{hint}; " if hint else "")
                + "pass --allow-long if it really is that long",
            )
        )
    return out


def _windows(n: int, min_len: int = 16, count: int = 20) -> int:
    """Samples per window: ``count`` windows of at least ``min_len`` samples (0: too short)."""
    if n < min_len:
        return 0
    return max(min_len, n // count)


def implied_gyro_arw(gyro: np.ndarray, axes, period: float, accel: np.ndarray | None = None, accel_axes=(False,) * 3) -> float:
    """White-noise density (rad/√s) implied at the stated ``period`` (s) by the sample-to-sample
    scatter of the quietest gyro axis in its quietest static window: σ = 1.4826·MAD(Δω)/√2,
    N = σ·√period.

    Differences cancel a constant rate (carousel) and slow tilt drift; the minimum over windows and
    axes skips vibrating or turning stretches and the turning axis. With a full accelerometer triad
    (FRD, m/s²) only windows whose mean specific force turns by less than ``STATIC_TURN_RAD`` between
    their two halves count (a tilting platform sampled coarsely shows its motion, not its noise).
    NaN when too short or never static.
    """
    g = np.asarray(gyro, dtype=float)[:, np.asarray(axes, dtype=bool)]
    m = _windows(g.shape[0] - 1)
    if m == 0 or g.shape[1] == 0:
        return float("nan")
    d = np.diff(g, axis=0)
    k = d.shape[0] // m
    d = d[: k * m].reshape(k, m, -1)
    mad = median(np.abs(d - median(d, axis=1, keepdims=True)), axis=1)  # (k, axes)
    sigma = 1.4826 * mad / np.sqrt(2.0)
    if accel is not None and all(accel_axes):
        a = np.asarray(accel, dtype=float)[1 : 1 + k * m].reshape(k, m, 3)
        h1, h2 = a[:, : m // 2].mean(axis=1), a[:, m // 2 :].mean(axis=1)
        with np.errstate(all="ignore"):
            c = np.sum(h1 * h2, axis=1) / (np.linalg.norm(h1, axis=1) * np.linalg.norm(h2, axis=1))
        static = np.arccos(np.clip(c, -1.0, 1.0)) < STATIC_TURN_RAD
        if not static.any():
            return float("nan")
        sigma = sigma[static]
    return float(np.min(sigma) * np.sqrt(period))


def check_gyro_noise(
    gyro: np.ndarray, axes, period: float, duration: float, *, accel=None, accel_axes=(False,) * 3, time_units: str | None = None
) -> list[Finding]:
    """Warn when the gyro noise implied at the stated period (static windows) is beyond any gyro
    worth aligning."""
    n = implied_gyro_arw(gyro, axes, period, accel, accel_axes)
    if not (np.isfinite(n) and n > ARW_WARN_RAD_RT_S):
        return []
    to = DEG / np.sqrt(HOUR)
    hint = ""
    if time_units is None:
        cands = time_unit_candidates(period, duration)
        if cands:
            unit, hz = cands[0]
            hint = f"; with --time-units {unit} ({_rate(hz)}) it would be {n * np.sqrt(TIME_UNITS[unit]) / to:.3g} deg/rt-h"
    return [
        Finding(
            "warning",
            f"columns gyro_x, gyro_y, gyro_z: the sample-to-sample noise implies an angle random walk of "
            f"{n / to:.3g} deg/rt-h at the stated {_rate(1 / period)}, beyond any gyro that can find north "
            f"(≤ {ARW_WARN_RAD_RT_S / to:g} deg/rt-h); check the time units or expect no heading{hint}",
        )
    ]


def vertical_axis(accel: np.ndarray) -> tuple[int, float] | None:
    """(axis index, sign) of the axis the specific force (m/s², any frame) points along in at least
    ``VERTICAL_FRACTION`` of the samples within 45°; sign +1 if f points along +axis. None if no
    axis is vertical that consistently. Needs all three axes (no NaN)."""
    f = np.asarray(accel, dtype=float)
    norm = np.linalg.norm(f, axis=1)
    ok = norm > 0
    if not ok.any():
        return None
    c = f[ok] / norm[ok, None]  # direction cosines
    for sign in (1.0, -1.0):
        frac = np.mean(sign * c > VERTICAL_COS, axis=0)
        i = int(np.argmax(frac))
        if frac[i] >= VERTICAL_FRACTION:
            return i, sign
    return None


def _frames_with_vertical(axis: int, sign: float, frames) -> list[str]:
    """Frames in which a static unit's specific force reads +g along ``sign``·axis ``axis``."""
    out = []
    for name, (perm, signs) in frames.items():
        # up in FRD is −z; in the frame, the column j with perm[2] == j carries z with sign signs[2]
        j = perm[2]
        up_sign = -1.0 * signs[2]
        if j == axis and up_sign == sign:
            out.append(name)
    return out


def check_frame(raw_accel: np.ndarray, accel_axes, frame: str, frames, explicit: bool = False) -> list[Finding]:
    """Gravity's axis and sign against ``frame``: ``raw_accel`` are the file's columns (before frame
    conversion), ``frames`` the map name → (perm, signs) of ``scenarios.logio.FRAMES``.

    A vertical z axis of the wrong sign is what a log in another frame looks like (an RFU log read as
    FRD): refused, naming the frames the data fit, unless the frame was given explicitly (``explicit``:
    the user says so — a unit mounted upside down), then a warning. A vertical x or y axis fits no
    supported frame, but it is also a real mounting (a unit on its side, pitched or rolled steeply; the
    estimators level from gravity in any attitude): a warning.
    """
    if not all(accel_axes):
        return []
    v = vertical_axis(raw_accel)
    if v is None:
        return []
    axis, sign = v
    fits = _frames_with_vertical(axis, sign, frames)
    if frame in fits:
        return []
    col = ("accel_x", "accel_y", "accel_z")[axis]
    ax = "xyz"[axis]
    reads = f"{col} ≈ {'+' if sign > 0 else '−'}g (the {ax} axis points {'up' if sign > 0 else 'down'}) in ≥ {VERTICAL_FRACTION:.0%} of the samples"
    claimed = f"frame {frame} reads accel_z ≈ {'−' if frame == 'FRD' else '+'}9.8 m/s² at rest"
    if fits:
        alts = " or ".join(f"--frame {f}" for f in fits)
        tail = f"the data look like {' or '.join(fits)}: pass {alts}"
        if len(fits) > 1:
            tail += " (they differ by 90° of heading: check which axis points forward)"
        if explicit:
            return [Finding("warning", f"columns accel_x, accel_y, accel_z: {reads}, but {claimed}: a unit mounted upside down? (if not, {tail})")]
        return [Finding("error", f"columns accel_x, accel_y, accel_z: {reads}, but {claimed}; {tail}, or pass --frame {frame} if the unit is mounted upside down")]
    return [
        Finding(
            "warning",
            f"columns accel_x, accel_y, accel_z: {reads}: the unit lies on its side or is steeply tilted; if the columns "
            f"are in another order than {frame}'s, reorder them so that z is vertical",
        )
    ]


def check_earth_rate(time: np.ndarray, gyro: np.ndarray, axes, bias_sigma, noise_density=None) -> list[Finding]:
    """Refuse rates that cannot contain the Earth rate: the median over windows of |mean ω| (rad/s,
    three axes needed) below half of Ω − 5·|σ_bias| − 5·(window noise). ``bias_sigma`` (rad/s, per
    axis) bounds the bias; ``noise_density`` (rad/√s) the window noise. Skipped when that lower
    bound is not positive (a bias that can hide the Earth rate)."""
    if not all(axes):
        return []
    g = np.asarray(gyro, dtype=float)
    t = np.asarray(time, dtype=float)
    m = _windows(g.shape[0])
    if m == 0:
        return []
    k = g.shape[0] // m
    win = g[: k * m].reshape(k, m, 3).mean(axis=1)
    T = max(float(t[m - 1] - t[0]), 1e-9)
    noise = 0.0 if noise_density is None else float(np.linalg.norm(noise_density)) / np.sqrt(T)
    floor = OMEGA_IE - EARTH_RATE_BIAS_SIGMAS * (float(np.linalg.norm(bias_sigma)) + noise)
    if not floor > 0:
        return []
    med = median(np.linalg.norm(win, axis=1))
    if med >= 0.5 * floor:
        return []
    to = DEG / HOUR
    return [
        Finding(
            "error",
            f"columns gyro_x, gyro_y, gyro_z: the gyros read {med / to:.3g} deg/h, below the Earth rate "
            f"{OMEGA_IE / to:.4g} deg/h that any gyro on Earth sees (bias bound {EARTH_RATE_BIAS_SIGMAS:g} sigma "
            f"= {EARTH_RATE_BIAS_SIGMAS * float(np.linalg.norm(bias_sigma)) / to:.3g} deg/h); the columns are not "
            "rates in rad/s: delta-angles need --increments, rad/s data must not be read with --gyro-units deg/s",
        )
    ]
