"""Attitude profiles: roll, pitch, yaw (rad) as smooth functions of time.

Random yaw ("bandwidth" B in [0, 10], the paper's heuristic): the yaw rate is a sum of 24 cosines with
random phases, frequencies log-spaced from 0.5/T up to f_max = 0.004·(1 + B) Hz, scaled to an RMS rate
of σ_ω = 0.02 + 2·B deg/s. B = 0 is nearly stationary (σ_ω = 0.02 deg/s, f_max = 4 mHz); B = 5 gives
σ_ω ≈ 10 deg/s up to 24 mHz; B = 10 gives σ_ω ≈ 20 deg/s up to 44 mHz. Yaw is the exact integral of
that rate, so the profile is smooth (C∞) and its gyro signal exact.

Random tilt: roll and pitch are independent sums of 16 sines with frequencies log-spaced up to
``tilt_bandwidth_hz``, scaled to an RMS of ``tilt_deg``.

Sway (a moored ship, a vehicle with its engine running): roll, pitch and yaw each oscillate as
A·sin(2π·t/T + φ) with its own amplitude A, period T and a phase φ uniform in [0, 2π).
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline

N_YAW_COMPONENTS = 24
N_TILT_COMPONENTS = 16


def random_yaw_parameters(bandwidth: float) -> tuple[float, float]:
    """(RMS yaw rate rad/s, highest frequency Hz) for the paper's bandwidth parameter."""
    return np.radians(0.02 + 2.0 * bandwidth), 0.004 * (1.0 + bandwidth)


def _fourier(rng: np.random.Generator, n: int, f_lo: float, f_hi: float):
    f = np.geomspace(f_lo, max(f_hi, f_lo * 1.0001), n)
    f = f * np.exp(rng.uniform(-0.1, 0.1, n))  # detune so that components do not lock
    phase = rng.uniform(0.0, 2.0 * np.pi, n)
    return f, phase


def sum_of_sines(t: np.ndarray, amp: np.ndarray, w: np.ndarray, phase: np.ndarray) -> np.ndarray:
    """Σ_j amp_j·sin(w_j·t + phase_j) at times t.

    On a uniform grid t_k = t_0 + k·h it splits k = a·B + b and uses
    sin(w(t_a + τ_b) + φ) = sin(w t_a + φ)cos(w τ_b) + cos(w t_a + φ)sin(w τ_b): two small matrix
    products instead of n·J sines (exact to rounding).
    """
    t = np.asarray(t, dtype=float)
    n = t.size
    h = (t[-1] - t[0]) / (n - 1) if n > 1 else 0.0
    uniform = n > 1024 and np.allclose(np.diff(t), h, rtol=0, atol=1e-9 * max(1.0, abs(t[-1])))
    if not uniform:
        return (amp * np.sin(np.outer(t, w) + phase)).sum(axis=1)
    B = 256
    na = -(-n // B)
    ta = t[0] + np.arange(na) * (B * h)
    tb = np.arange(B) * h
    wa = np.outer(ta, w) + phase
    wb = np.outer(tb, w)
    out = np.sin(wa) @ (amp[:, None] * np.cos(wb).T) + np.cos(wa) @ (amp[:, None] * np.sin(wb).T)
    return out.ravel()[:n]


def random_yaw(t: np.ndarray, rng: np.random.Generator, bandwidth: float, duration: float) -> np.ndarray:
    """Yaw offset (rad, starts at 0) of the random-yaw motion at times t."""
    rms, f_hi = random_yaw_parameters(bandwidth)
    f, phase = _fourier(rng, N_YAW_COMPONENTS, 0.5 / max(duration, 1.0), f_hi)
    amp = rms * np.sqrt(2.0 / N_YAW_COMPONENTS)
    w = 2.0 * np.pi * f
    # ψ(t) = Σ a/w [sin(w t + φ) − sin φ]  (exact integral of Σ a cos(w t + φ))
    a = np.full(w.size, amp) / w
    return sum_of_sines(t, a, w, phase) - np.sum(a * np.sin(phase))


def random_tilt(t: np.ndarray, rng: np.random.Generator, rms: float, f_hi: float, duration: float) -> np.ndarray:
    """Zero-start random angle (rad) with the given RMS and bandwidth."""
    f, phase = _fourier(rng, N_TILT_COMPONENTS, min(0.5 / max(duration, 1.0), f_hi / 4.0), f_hi)
    amp = rms * np.sqrt(2.0 / N_TILT_COMPONENTS)
    a = np.full(f.size, amp)
    return sum_of_sines(t, a, 2.0 * np.pi * f, phase) - np.sum(a * np.sin(phase))


def sway(t: np.ndarray, rng: np.random.Generator, amplitude: np.ndarray, period: np.ndarray):
    """(roll, pitch, yaw) offsets (rad) of the sway motion at times t: amplitudes (3,) rad, periods (3,) s,
    random phases; the yaw offset starts at 0."""
    phase = rng.uniform(0.0, 2.0 * np.pi, 3)
    w = 2.0 * np.pi / np.asarray(period, dtype=float)
    a = np.asarray(amplitude, dtype=float)
    ang = a * np.sin(np.multiply.outer(t, w) + phase)
    return ang[:, 0], ang[:, 1], ang[:, 2] - a[2] * np.sin(phase[2])


def maytag_yaw(t: np.ndarray, positions: int, dwell: float, turn_rate: float) -> np.ndarray:
    """Yaw offset (rad) of maytag indexing: dwell, turn, dwell ...

    Two positions alternate 0° → 180° → 0° (turning back and forth); four positions step +90° each time.
    Turns follow Δ·(1 − cos πs)/2, s ∈ [0, 1], so the peak rate is ``turn_rate`` (rad/s) and the
    rate is continuous.
    """
    step = np.pi if positions == 2 else np.pi / 2.0
    t_turn = np.pi * step / (2.0 * turn_rate)
    period = dwell + t_turn
    k = np.floor(np.maximum(t, 0.0) / period)
    s = np.clip((np.maximum(t, 0.0) - k * period - dwell) / t_turn, 0.0, 1.0)
    frac = 0.5 * (1.0 - np.cos(np.pi * s))
    if positions == 2:
        # after k completed turns the platform sits at 0 (k even) or π (k odd); the next turn reverses
        base = np.where(k % 2 == 0, 0.0, np.pi)
        sign = np.where(k % 2 == 0, 1.0, -1.0)
        return base + sign * step * frac
    return (k + frac) * step


def load_profile(path: str):
    """Read a CSV attitude profile with columns time (s), roll, pitch, yaw (degrees)."""
    import pandas as pd

    df = pd.read_csv(path)
    missing = [c for c in ("time", "roll", "pitch", "yaw") if c not in df.columns]
    if missing:
        raise ValueError(f"{path}: attitude profile lacks columns {missing} (expected time, roll, pitch, yaw in degrees)")
    a = df[["time", "roll", "pitch", "yaw"]].to_numpy(dtype=float)
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{path}: attitude profile has non-finite values")
    if np.any(np.diff(a[:, 0]) <= 0):
        raise ValueError(f"{path}: attitude profile time must increase")
    return a


def profile_attitude(t: np.ndarray, table: np.ndarray):
    """(roll, pitch, yaw) in rad at times t from a profile table, by cubic splines of unwrapped angles."""
    tt = table[:, 0] - table[0, 0]
    ang = np.unwrap(np.radians(table[:, 1:4]), axis=0)
    spline = CubicSpline(tt, ang, axis=0, bc_type="natural")
    tc = np.clip(t, 0.0, tt[-1])
    out = spline(tc)
    return out[:, 0], out[:, 1], out[:, 2]
