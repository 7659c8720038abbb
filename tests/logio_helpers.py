"""Helpers shared by the IMU log I/O tests (test_logio_roundtrip, test_logio_refusals, test_logio_fuzz).

Records are FRD, s, rad/s and m/s², as ``read_log`` returns them; ``frame_of`` lays one out in the
log's columns (scenarios.logformat), ``write_df`` writes such a table as CSV.
"""

from __future__ import annotations

import os

import numpy as np
import pandas as pd
import pytest

from northbench.scenarios import logio
from northbench.scenarios.earth import earth_rate_ned
from northbench.scenarios.logio import LogError, read_log
from northbench.scenarios.record import ImuRecord


def make_record(n=1000, rate_hz=100.0, seed=0, t0=3.25) -> ImuRecord:
    rng = np.random.default_rng(seed)
    time = t0 + np.arange(n) / rate_hz
    gyro = 1e-4 + rng.normal(0.0, 2e-5, (n, 3))
    gyro[:, 2] += 0.1
    accel = np.array([0.0, 0.0, -9.8]) + rng.normal(0.0, 0.01, (n, 3))
    return ImuRecord(time, gyro, accel)


def static_record(n=600, rate_hz=100.0, seed=1, latitude=0.8) -> ImuRecord:
    rng = np.random.default_rng(seed)
    time = np.arange(n) / rate_hz
    gyro = earth_rate_ned(latitude) + rng.normal(0.0, 1e-6, (n, 3))
    accel = np.array([0.0, 0.0, -9.81]) + rng.normal(0.0, 1e-3, (n, 3))
    return ImuRecord(time, gyro, accel)


def same_bits(a, b) -> bool:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return a.shape == b.shape and bool(np.array_equal(a.view(np.int64), b.view(np.int64)))


def frame_of(rec: ImuRecord) -> pd.DataFrame:
    d = {"time": rec.time}
    d.update({c: rec.gyro[:, i] for i, c in enumerate(logio.GYRO_COLUMNS)})
    d.update({c: rec.accel[:, i] for i, c in enumerate(logio.ACCEL_COLUMNS)})
    return pd.DataFrame(d)


def write_df(df: pd.DataFrame, path) -> None:
    df.to_csv(path, index=False, na_rep="")


def refused(path, *parts, **kw) -> str:
    """read_log(path) must raise LogError with a one-line message naming the file and ``parts``."""
    with pytest.raises(LogError) as ei:
        read_log(path, **kw)
    msg = str(ei.value)
    assert "\n" not in msg and "\r" not in msg, msg
    assert os.fspath(path) in msg, msg
    for p in parts:
        assert p in msg, f"{p!r} not in {msg!r}"
    return msg
