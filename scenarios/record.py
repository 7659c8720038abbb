"""The IMU record an estimator sees, and the Truth it never sees.

Sample convention: row k holds the *mean* angular rate (rad/s) and mean specific force (m/s²) over the
interval (t_{k−1}, t_k] (what an integrating IMU reports as increment / dt). Row 0 therefore covers the
interval just before t_0, and an estimator propagating from t_0 uses rows 1..n−1. Body frame FRD.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, Any

import numpy as np

from .earth import attitude_from_euler
from .median import median

if TYPE_CHECKING:  # scipy.spatial is imported on use
    from scipy.spatial.transform import Rotation


@dataclass
class ImuRecord:
    """Gyro (rad/s) and accelerometer (m/s², specific force) samples in the FRD body frame.

    Absent channels are NaN and flagged False in ``gyro_axes`` / ``accel_axes``.
    """

    time: np.ndarray  # (n,) s
    gyro: np.ndarray  # (n, 3) rad/s
    accel: np.ndarray  # (n, 3) m/s^2
    gyro_axes: tuple[bool, bool, bool] = (True, True, True)
    accel_axes: tuple[bool, bool, bool] = (True, True, True)
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self):
        self.time = np.asarray(self.time, dtype=float)
        self.gyro = np.asarray(self.gyro, dtype=float).reshape(-1, 3)
        self.accel = np.asarray(self.accel, dtype=float).reshape(-1, 3)
        self.gyro_axes = tuple(bool(a) for a in self.gyro_axes)
        self.accel_axes = tuple(bool(a) for a in self.accel_axes)

    @property
    def n(self) -> int:
        return int(self.time.size)

    @cached_property
    def dt(self) -> float:
        """Median sample period (s); records are not modified after construction."""
        return median(np.diff(self.time)) if self.n > 1 else float("nan")

    @property
    def rate_hz(self) -> float:
        return 1.0 / self.dt

    @property
    def duration(self) -> float:
        return float(self.time[-1] - self.time[0]) if self.n else 0.0

    def head(self, t_end: float) -> "ImuRecord":
        """The record truncated to samples with time ≤ t_end (s, absolute record time)."""
        k = int(np.searchsorted(self.time, t_end, side="right"))
        return ImuRecord(self.time[:k], self.gyro[:k], self.accel[:k], self.gyro_axes, self.accel_axes, dict(self.meta))


@dataclass
class Truth:
    """What the simulator actually did: attitude over time and the sensor errors applied."""

    time: np.ndarray  # (n,) s
    roll: np.ndarray  # (n,) rad
    pitch: np.ndarray  # (n,) rad
    yaw: np.ndarray  # (n,) rad, heading clockwise from north, wrapped to (−π, π]
    latitude: float  # rad
    gyro_bias: np.ndarray  # (3,) rad/s, constant part
    accel_bias: np.ndarray  # (3,) m/s^2, constant part
    gyro_bias_t: np.ndarray  # (n, 3) total slowly-varying gyro bias (constant + Gauss–Markov + rate random walk)
    accel_bias_t: np.ndarray  # (n, 3)
    gyro_scale: np.ndarray  # (3,) fractional scale-factor error applied
    accel_scale: np.ndarray  # (3,)
    sensor: Any = None  # scenarios.sensors.SensorModel
    spec: dict[str, Any] = field(default_factory=dict)

    @property
    def heading0(self) -> float:
        return float(self.yaw[0])

    @property
    def heading_end(self) -> float:
        return float(self.yaw[-1])

    def attitude(self) -> "Rotation":
        """C_nb at every sample time."""
        return attitude_from_euler(self.roll, self.pitch, self.yaw)

    def heading_at(self, times) -> np.ndarray:
        """True heading (rad, wrapped) at the sample at or just before each time."""
        idx = np.clip(np.searchsorted(self.time, np.asarray(times, dtype=float) + 1e-9, side="right") - 1, 0, self.time.size - 1)
        return self.yaw[idx]

    def gyro_bias_at(self, times) -> np.ndarray:
        idx = np.clip(np.searchsorted(self.time, np.asarray(times, dtype=float) + 1e-9, side="right") - 1, 0, self.time.size - 1)
        return self.gyro_bias_t[idx]
