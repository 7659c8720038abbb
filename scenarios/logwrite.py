"""IMU log writer: an ``ImuRecord`` (FRD, rad/s, m/s²) to a CSV or Parquet log, atomically.

The format is that of scenarios.logformat; scenarios.logio reads it back bit for bit. The file is
written through scenarios.atomic: a failed write leaves an existing file as it was.
"""

from __future__ import annotations

import io
import os
from collections.abc import Callable

import numpy as np
import pandas as pd

from .atomic import _atomic_open
from .logformat import (
    ACCEL_COLUMNS,
    COLUMNS,
    GYRO_COLUMNS,
    TIME_COLUMN,
    _convert_frame,
    _fail,
    _frame,
    _periods,
    log_format,
)
from .record import ImuRecord

__all__ = ["CSV_HEADER", "csv_rows", "write_log"]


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


def _write_csv(df: pd.DataFrame, f, header: bool = True) -> None:
    # float_format=None: pandas writes the shortest repr of each float64, so reading back is bit-exact.
    df.to_csv(f, index=False, header=header, na_rep="", float_format=None, lineterminator="\n")


CSV_HEADER = ",".join(COLUMNS) + "\n"  # the header line write_log writes to a CSV log


def csv_rows(record: ImuRecord, *, frame: str = "FRD", increments: bool = False, path="-") -> Callable[[int, int], str]:
    """The CSV text ``write_log`` writes, in pieces (a log written as it goes: ``simulate --realtime``):
    a function ``(i, j)`` → the lines of rows i..j−1, without the header (``CSV_HEADER``). The header
    and the pieces joined are write_log's CSV file, byte for byte. Bad arguments: LogError naming
    ``path``."""
    df = _frame_for_write(record, os.fspath(path), frame, increments)

    def rows(i: int, j: int) -> str:
        buf = io.StringIO()
        _write_csv(df.iloc[i:j], buf, header=False)
        return buf.getvalue()

    return rows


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
