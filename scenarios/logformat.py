"""The IMU log format shared by the reader (scenarios.logio) and the writer (scenarios.logwrite).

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
"""

from __future__ import annotations

import os

import numpy as np

from .atomic import _one_line
from .median import median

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


class LogError(ValueError):
    """An IMU log cannot be read or written; the one-line message names the file, column and row."""


def _fail(path, msg: str) -> LogError:
    return LogError(_one_line(f"{os.fspath(path)}: {msg}"))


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
    return np.concatenate([[median(d)], d])

