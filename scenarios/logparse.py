"""Parsing an IMU log file (scenarios.logformat) into its named columns; any parser failure is a LogError.

Also the cheap look at a large file's first rows and last row (``_prescan``), so that a wrong time unit
or days of data are refused before the whole file is parsed.
"""

from __future__ import annotations

import io
import math
import os
import warnings
from collections.abc import Callable

import numpy as np
import pandas as pd

from .atomic import _one_line
from .logformat import COLUMNS, TIME_COLUMN, LogError, _fail

_PANDAS_MAJOR_MINOR = tuple(int(p) for p in pd.__version__.split(".")[:2] if p.isdigit())
# pandas ≥ 3.1 parses every float with a correctly rounded converter and deprecates float_precision;
# before that, "round_trip" is needed for a bit-exact CSV round trip.
_CSV_FLOAT_KW = {} if _PANDAS_MAJOR_MINOR >= (3, 1) else {"float_precision": "round_trip"}


def _exc(e: BaseException) -> str:
    text = _one_line(str(e))
    return f"{type(e).__name__}: {text[:200] + '…' if len(text) > 200 else text}"


def _read_table(path, fmt: str, data: bytes | None = None) -> tuple[list[str], Callable[[str], pd.Series], int]:
    """Parse the file; return (header names, column getter, number of rows). Any parser failure is
    a LogError. ``data``: the CSV text itself (the warm-up window of scenarios.logstream), parsed
    exactly as a file holding it would be; ``path`` then only names it in messages."""
    what = "CSV" if fmt == "csv" else "Parquet"

    def src():
        return path if data is None else io.BytesIO(data)

    try:
        if fmt == "csv":
            try:
                head = pd.read_csv(src(), header=None, nrows=1, dtype=str, keep_default_na=False, na_filter=False)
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
                df = pd.read_csv(src(), header=0, index_col=False, low_memory=False, **_CSV_FLOAT_KW)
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
