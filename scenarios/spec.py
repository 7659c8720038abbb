"""Scenario specification: motion, place, duration and sensor errors, in edge units (degrees, °/h).

A spec is plain data. ``ScenarioSpec.from_mapping`` validates a dict (from TOML or JSON) and names the
key path of anything wrong; ``to_dict`` gives the canonical form used in content keys.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np

from . import units as u
from .sensors import SensorModel, TriadErrors, grade_names, sensor_model

MOTIONS = ("static", "carousel", "maytag", "random-yaw", "profile", "sway")
# a moored ship's sway (roll, pitch, yaw): amplitudes in degrees, periods in s, and the IMU's place from the
# centre of rotation (body FRD, m: 5 m above it)
SWAY_AMPLITUDE_DEG = (5.0, 2.0, 1.0)
SWAY_PERIOD_S = (10.0, 8.0, 12.0)
SWAY_LEVER_ARM_M = (0.0, 0.0, -5.0)
# keys written by ``to_dict`` only when set, so that the content keys of specs without them are unchanged
OPTIONAL_KEYS = ("noise_file", "sway_amplitude_deg", "sway_period_s", "lever_arm_m")


class SpecError(ValueError):
    """A scenario or campaign specification is invalid; the message names the key path."""


def _num(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool)


# field name → (check, description); a check returns True when the value is acceptable
def _finite(v):
    return _num(v) and math.isfinite(v)


def _axes_ok(v):
    return isinstance(v, str) and len(v) >= 1 and set(v) <= set("xyz") and len(set(v)) == len(v)


def _per_axis(check):
    def ok(v):
        if v is None:
            return True
        if isinstance(v, (list, tuple)):
            return len(v) == 3 and all(check(x) for x in v)
        return check(v)

    return ok


_nonneg = lambda v: _finite(v) and v >= 0  # noqa: E731

_CHECKS: dict[str, tuple[Any, str]] = {
    "motion": (lambda v: v in MOTIONS, f"one of {list(MOTIONS)}"),
    "latitude_deg": (lambda v: _finite(v) and -90 <= v <= 90, "a latitude in [-90, 90] degrees"),
    "heading_deg": (lambda v: v is None or _finite(v), "a finite heading in degrees, or absent for a random one"),
    "duration_s": (lambda v: _finite(v) and 0 < v <= 86400, "a duration in (0, 86400] s"),
    "rate_hz": (lambda v: _finite(v) and 1 <= v <= 10000, "a sample rate in [1, 10000] Hz"),
    "grade": (lambda v: isinstance(v, str) and _grade_ok(v), f"a grade: one of {grade_names()} or a mix 'xy=G1,z=G2'"),
    "yaw_rate_deg_s": (lambda v: _finite(v) and abs(v) <= 1000, "a yaw rate in [-1000, 1000] deg/s"),
    "bandwidth": (lambda v: _finite(v) and 0 <= v <= 10, "a bandwidth in [0, 10]"),
    "maytag_positions": (lambda v: v in (2, 4), "2 or 4"),
    "maytag_dwell_s": (lambda v: _finite(v) and v > 0, "a dwell time > 0 s"),
    "maytag_turn_rate_deg_s": (lambda v: _finite(v) and 0 < v <= 1000, "a peak turn rate in (0, 1000] deg/s"),
    "tilt_deg": (lambda v: _finite(v) and 0 <= v <= 45, "a tilt amplitude in [0, 45] degrees"),
    "tilt_bandwidth_hz": (lambda v: _finite(v) and 0 < v <= 10, "a tilt bandwidth in (0, 10] Hz"),
    "tilt_drift_deg_h": (lambda v: _finite(v) and abs(v) <= 360, "a tilt drift in [-360, 360] deg/h"),
    "roll_deg": (lambda v: _finite(v) and abs(v) <= 80, "a roll in [-80, 80] degrees"),
    "pitch_deg": (lambda v: _finite(v) and abs(v) <= 80, "a pitch in [-80, 80] degrees"),
    "profile": (lambda v: v is None or isinstance(v, str), "a path to a CSV with columns time, roll, pitch, yaw (degrees)"),
    "gyro_axes": (_axes_ok, "the present gyro axes, e.g. 'xyz' or 'xz'"),
    "accel_axes": (_axes_ok, "the present accelerometer axes, e.g. 'xyz'"),
    "gyro_bias_sigma_deg_h": (_per_axis(_nonneg), "a gyro bias sigma >= 0 deg/h (one number or three)"),
    "gyro_bias_deg_h": (_per_axis(_finite), "a fixed gyro bias in deg/h (one number or three)"),
    "gyro_arw_deg_rt_h": (_per_axis(_nonneg), "an angle random walk >= 0 deg/rt-h (one number or three)"),
    "gyro_sigma_deg_h": (_per_axis(_nonneg), "a per-sample gyro sigma >= 0 deg/h at the sample rate"),
    "gyro_instability_deg_h": (_per_axis(_nonneg), "a Gauss-Markov bias sigma >= 0 deg/h"),
    "gyro_correlation_time_s": (_per_axis(lambda v: _finite(v) and v > 0), "a correlation time > 0 s"),
    "gyro_rrw_deg_h_rt_h": (_per_axis(_nonneg), "a rate random walk >= 0 deg/h/rt-h"),
    "gyro_scale_ppm": (_per_axis(_finite), "a scale-factor error in ppm"),
    "accel_bias_sigma_mg": (_per_axis(_nonneg), "an accelerometer bias sigma >= 0 mg"),
    "accel_bias_mg": (_per_axis(_finite), "a fixed accelerometer bias in mg"),
    "accel_vrw_m_s_rt_h": (_per_axis(_nonneg), "a velocity random walk >= 0 m/s/rt-h"),
    "accel_instability_mg": (_per_axis(_nonneg), "a Gauss-Markov accelerometer bias sigma >= 0 mg"),
    "accel_correlation_time_s": (_per_axis(lambda v: _finite(v) and v > 0), "a correlation time > 0 s"),
    "accel_scale_ppm": (_per_axis(_finite), "a scale-factor error in ppm"),
    "vibration_m_s2": (lambda v: _finite(v) and 0 <= v <= 100, "an RMS vibration specific force in [0, 100] m/s^2"),
    "noise_file": (lambda v: v is None or (isinstance(v, str) and len(v) > 0), "a path to a noise file (TOML, scenarios/noisefile.py)"),
    "sway_amplitude_deg": (lambda v: v is None or _triple(v, lambda x: 0 <= x <= 45), "three sway amplitudes (roll, pitch, yaw) in [0, 45] degrees"),
    "sway_period_s": (lambda v: v is None or _triple(v, lambda x: 0.1 <= x <= 3600), "three sway periods (roll, pitch, yaw) in [0.1, 3600] s"),
    "lever_arm_m": (lambda v: v is None or _triple(v, lambda x: abs(x) <= 1000), "the IMU's position from the centre of rotation: three numbers (body x, y, z, FRD) within 1000 m"),
}


def _triple(v, ok) -> bool:
    return isinstance(v, (list, tuple)) and len(v) == 3 and all(_finite(x) and ok(x) for x in v)


def _grade_ok(v: str) -> bool:
    try:
        sensor_model(v)
        return True
    except ValueError:
        return False


@dataclass(frozen=True)
class ScenarioSpec:
    """One scenario. Angles in degrees, rates in deg/s, sensor figures in °/h, °/√h, mg, m/s/√h."""

    motion: str = "static"
    latitude_deg: float = 40.0
    heading_deg: float | None = None  # None: uniform random per run
    duration_s: float = 600.0
    rate_hz: float = 100.0
    grade: str = "tactical"
    # carousel
    yaw_rate_deg_s: float = 6.0
    # random yaw: bandwidth 0 (nearly stationary) .. 10 (high rotational dynamics), see motion.py
    bandwidth: float = 5.0
    # maytag indexing
    maytag_positions: int = 2
    maytag_dwell_s: float = 60.0
    maytag_turn_rate_deg_s: float = 30.0
    # tilt on top of any motion
    tilt_deg: float = 0.0  # RMS of random roll and pitch
    tilt_bandwidth_hz: float = 0.05
    tilt_drift_deg_h: float = 0.0  # slow linear pitch drift
    roll_deg: float = 0.0
    pitch_deg: float = 0.0
    profile: str | None = None
    # axes present (absent channels are NaN in the log)
    gyro_axes: str = "xyz"
    accel_axes: str = "xyz"
    # sensor overrides (None: from the grade)
    gyro_bias_sigma_deg_h: Any = None
    gyro_bias_deg_h: Any = None
    gyro_arw_deg_rt_h: Any = None
    gyro_sigma_deg_h: Any = None
    gyro_instability_deg_h: Any = None
    gyro_correlation_time_s: Any = None
    gyro_rrw_deg_h_rt_h: Any = None
    gyro_scale_ppm: Any = None
    accel_bias_sigma_mg: Any = None
    accel_bias_mg: Any = None
    accel_vrw_m_s_rt_h: Any = None
    accel_instability_mg: Any = None
    accel_correlation_time_s: Any = None
    accel_scale_ppm: Any = None
    vibration_m_s2: float = 0.0
    # a noise file (scenarios/noisefile.py) in place of the grade's figures; the overrides above still apply
    noise_file: str | None = None
    # sway: (roll, pitch, yaw) amplitudes (deg) and periods (s); None: a moored ship's (SWAY_AMPLITUDE_DEG, SWAY_PERIOD_S)
    sway_amplitude_deg: Any = None
    sway_period_s: Any = None
    # the IMU's position from the centre of rotation (body FRD, m); None: SWAY_LEVER_ARM_M for sway, at the centre otherwise
    lever_arm_m: Any = None

    def __post_init__(self):
        self.validate()

    def validate(self, where: str = "scenario") -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            check, what = _CHECKS[f.name]
            if f.default is None and v is None:
                continue
            if not check(v):
                raise SpecError(f"{where}.{f.name}: expected {what}, got {v!r}")
        if self.gyro_arw_deg_rt_h is not None and self.gyro_sigma_deg_h is not None:
            raise SpecError(f"{where}: give gyro_arw_deg_rt_h or gyro_sigma_deg_h, not both")
        if self.motion == "profile" and not self.profile:
            raise SpecError(f"{where}.profile: motion 'profile' needs a profile CSV path")
        for k in ("sway_amplitude_deg", "sway_period_s"):
            if getattr(self, k) is not None and self.motion != "sway":
                raise SpecError(f"{where}.{k}: applies to motion 'sway' only, not {self.motion!r}")

    @classmethod
    def from_mapping(cls, data: dict, where: str = "scenario") -> "ScenarioSpec":
        if not isinstance(data, dict):
            raise SpecError(f"{where}: expected a table of scenario keys, got {type(data).__name__}")
        known = {f.name for f in fields(cls)}
        for k in data:
            if k not in known:
                raise SpecError(f"{where}.{k}: unknown key (known: {', '.join(sorted(known))})")
        values = {}
        for k, v in data.items():
            if isinstance(v, int) and not isinstance(v, bool) and k not in ("maytag_positions",):
                v = float(v)
            if isinstance(v, list):
                v = tuple(float(x) if _num(x) else x for x in v)
            values[k] = v
        obj = cls.__new__(cls)
        for f in fields(cls):
            object.__setattr__(obj, f.name, values.get(f.name, f.default))
        obj.validate(where)
        return obj

    def replace(self, **changes) -> "ScenarioSpec":
        return replace(self, **changes)

    def to_dict(self) -> dict:
        """Canonical dict: every field, lists for per-axis values; the OPTIONAL_KEYS only when set (so the
        content keys of specs without them are unchanged). The key holds a noise file's path, not its content."""
        out = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name in OPTIONAL_KEYS and v is None:
                continue
            out[f.name] = list(v) if isinstance(v, tuple) else v
        return out

    @property
    def latitude(self) -> float:
        return float(np.radians(self.latitude_deg))

    def sway(self) -> tuple[np.ndarray, np.ndarray]:
        """(amplitudes rad, periods s) of the sway motion's roll, pitch and yaw."""
        a = SWAY_AMPLITUDE_DEG if self.sway_amplitude_deg is None else self.sway_amplitude_deg
        p = SWAY_PERIOD_S if self.sway_period_s is None else self.sway_period_s
        return np.radians(np.asarray(a, dtype=float)), np.asarray(p, dtype=float)

    def lever_arm(self) -> np.ndarray | None:
        """The IMU's position from the centre of rotation (3,), m, body FRD; None when at the centre."""
        r = self.lever_arm_m if self.lever_arm_m is not None else (SWAY_LEVER_ARM_M if self.motion == "sway" else None)
        if r is None or not np.any(np.asarray(r, dtype=float)):
            return None
        return np.asarray(r, dtype=float)

    def sensor_model(self) -> SensorModel:
        """The grade preset (or the noise file) with this spec's overrides and axis presence applied."""
        if self.noise_file is not None:
            from .noisefile import NoiseFileError, load

            try:
                base = load(self.noise_file).sensor_model()
            except NoiseFileError as e:
                raise SpecError(f"scenario.noise_file: {e}") from None
        else:
            base = sensor_model(self.grade)
        g, a = base.gyro, base.accel
        gk: dict[str, Any] = {}
        if self.gyro_bias_sigma_deg_h is not None:
            gk["bias_sigma"] = u.deg_h_to_rad_s(self.gyro_bias_sigma_deg_h)
        if self.gyro_bias_deg_h is not None:
            gk["bias"] = u.deg_h_to_rad_s(self.gyro_bias_deg_h)
        if self.gyro_arw_deg_rt_h is not None:
            gk["noise_density"] = u.deg_rt_h_to_rad_rt_s(self.gyro_arw_deg_rt_h)
        if self.gyro_sigma_deg_h is not None:
            gk["noise_density"] = u.sample_sigma_to_density(u.deg_h_to_rad_s(self.gyro_sigma_deg_h), self.rate_hz)
        if self.gyro_instability_deg_h is not None:
            gk["instability"] = u.deg_h_to_rad_s(self.gyro_instability_deg_h)
        if self.gyro_correlation_time_s is not None:
            gk["correlation_time"] = self.gyro_correlation_time_s
        if self.gyro_rrw_deg_h_rt_h is not None:
            gk["random_walk"] = u.deg_h_rt_h_to_rad_s_rt_s(self.gyro_rrw_deg_h_rt_h)
        if self.gyro_scale_ppm is not None:
            gk["scale_factor"] = np.asarray(self.gyro_scale_ppm, dtype=float) * 1e-6
        ak: dict[str, Any] = {}
        if self.accel_bias_sigma_mg is not None:
            ak["bias_sigma"] = u.mg_to_m_s2(self.accel_bias_sigma_mg)
        if self.accel_bias_mg is not None:
            ak["bias"] = u.mg_to_m_s2(self.accel_bias_mg)
        if self.accel_vrw_m_s_rt_h is not None:
            ak["noise_density"] = u.m_s_rt_h_to_m_s2_rt_s(self.accel_vrw_m_s_rt_h)
        if self.accel_instability_mg is not None:
            ak["instability"] = u.mg_to_m_s2(self.accel_instability_mg)
        if self.accel_correlation_time_s is not None:
            ak["correlation_time"] = self.accel_correlation_time_s
        if self.accel_scale_ppm is not None:
            ak["scale_factor"] = np.asarray(self.accel_scale_ppm, dtype=float) * 1e-6
        gk["present"] = tuple(c in self.gyro_axes for c in "xyz")
        ak["present"] = tuple(c in self.accel_axes for c in "xyz")
        gyro: TriadErrors = dataclasses.replace(g, **gk)
        accel: TriadErrors = dataclasses.replace(a, **ak)
        return SensorModel(name=base.name, gyro=gyro, accel=accel, source=base.source)
