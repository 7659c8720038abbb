"""Parsing an IMU log file (scenarios.logformat) into its named columns; any parser failure is a LogError.

A CSV of bare names and plain numbers (the common case) is read by pyarrow's CSV reader, or where it
declines by numpy (its C reader, else scenarios.logfields), bit for bit as pandas reads it, and pandas
is not imported; anything else (quotes, a BOM, ragged rows, text in a number's place, Parquet) is read
by pandas or pyarrow, which judge and name what is wrong.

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

from .atomic import _one_line
from .logfields import _lines, _no_blank, _to_float as _fields_to_float, _tokens
from .logformat import COLUMNS, TIME_COLUMN, LogError, _fail
from .median import median

PLAIN_MAX_BYTES = 1 << 30  # a larger CSV is parsed by pandas (numpy's path holds the whole text)


def _csv_float_kw() -> dict:
    """pandas ≥ 3.1 parses every float with a correctly rounded converter and deprecates float_precision;
    before that, "round_trip" is needed for a bit-exact CSV round trip."""
    import pandas as pd

    major_minor = tuple(int(p) for p in pd.__version__.split(".")[:2] if p.isdigit())
    return {} if major_minor >= (3, 1) else {"float_precision": "round_trip"}


def _exc(e: BaseException) -> str:
    text = _one_line(str(e))
    return f"{type(e).__name__}: {text[:200] + '…' if len(text) > 200 else text}"


def _plain_csv(path, data: bytes | None) -> tuple[list[str], np.ndarray] | None:
    """(names, values (rows, columns)) of a CSV with a header of distinct bare names, at least one of them
    a log column, and rows of plain numbers or empty fields, read as pandas reads them; None for
    anything else, which the pandas path then parses and judges."""
    try:
        if data is None:
            if os.path.getsize(path) > PLAIN_MAX_BYTES:
                return None
            with open(path, "rb") as fh:
                raw = fh.read()
        else:
            raw = bytes(data)
    except (OSError, TypeError, ValueError):
        return None
    if b'"' in raw or raw.startswith(b"\xef\xbb\xbf"):
        return None
    nl = raw.find(b"\n")
    if nl < 0:
        return None
    try:
        names = [c.strip() for c in raw[:nl].rstrip(b"\r").decode("utf-8").split(",")]
    except UnicodeDecodeError:
        return None
    if not all(names) or len(set(names)) != len(names) or not any(c in COLUMNS for c in names):
        return None
    body = raw[nl + 1 :] if raw.endswith(b"\n") else raw[nl + 1 :] + b"\n"
    if len(body) < 2:
        return None
    fast = _numbers_only(body, len(names))
    if fast is not None:
        return names, fast
    starts, ends, fields, blank = _lines(body)
    if blank.all() or np.any(fields[~blank] != len(names)):
        return None
    block = _no_blank(body, starts, ends, blank)
    try:
        values, bad_row, _ = _fields_to_float(_tokens(block, len(names), range(len(names))), b"_" in block)
    except (ValueError, UnicodeError):
        return None
    return None if bad_row is not None else (names, values)


def _numbers_only(body: bytes, ncols: int) -> np.ndarray | None:
    """The rows of a CSV body that holds nothing but numbers in every field (no empty field, no NA
    spelling, no '_'), by pyarrow's reader or else numpy's C reader; None for anything else. Both
    conversions are correctly rounded, as pandas' is."""
    fast = _arrow_numbers(body, ncols)  # it refuses an empty field and '_' itself
    if fast is not None:
        return fast
    if b"_" in body or b",," in body or b",\n" in body or b"\n," in body or body.startswith(b","):
        return None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # an empty input is a warning in numpy: not this path
            v = np.loadtxt(io.BytesIO(body), delimiter=",", comments=None, dtype=np.float64, ndmin=2, encoding="latin-1")
    except (ValueError, UserWarning):
        return None
    if v.ndim != 2 or v.shape[1] != ncols or v.shape[0] == 0:
        return None
    return v


def _arrow_numbers(body: bytes, ncols: int) -> np.ndarray | None:
    """``_numbers_only`` by pyarrow's CSV reader: correctly rounded too, and several times faster than
    numpy's on long decimals; None where it declines (spaces round a number, a blank field, a row of
    another length, any text), which numpy's reader then judges."""
    import pyarrow as pa
    import pyarrow.csv as pcsv

    names = [f"c{j}" for j in range(ncols)]
    try:
        table = pcsv.read_csv(
            pa.BufferReader(body),
            read_options=pcsv.ReadOptions(column_names=names),
            parse_options=pcsv.ParseOptions(quote_char=False, escape_char=False),
            convert_options=pcsv.ConvertOptions(
                column_types={n: pa.float64() for n in names}, null_values=[], strings_can_be_null=False, quoted_strings_can_be_null=False
            ),
        )
    except (pa.ArrowException, ValueError):
        return None
    if table.num_columns != ncols or table.num_rows == 0:
        return None
    out = np.empty((table.num_rows, ncols))
    for j, column in enumerate(table.columns):
        at = 0
        for chunk in column.chunks:  # the values buffer as it is: Array.to_numpy would import pandas
            if chunk.null_count:
                return None
            n = len(chunk)
            out[at : at + n, j] = np.frombuffer(chunk.buffers()[1], dtype=np.float64, count=n, offset=8 * chunk.offset)
            at += n
    return out


def _read_table(path, fmt: str, data: bytes | None = None) -> tuple[list[str], Callable, int]:
    """Parse the file; return (header names, column getter, number of rows); the getter returns a
    float array (numpy's path) or a pandas Series. Any parser failure is a LogError. ``data``: the CSV
    text itself (the warm-up window of scenarios.logstream), parsed exactly as a file holding it would
    be; ``path`` then only names it in messages."""
    what = "CSV" if fmt == "csv" else "Parquet"

    def src():
        return path if data is None else io.BytesIO(data)

    if fmt == "csv":
        plain = _plain_csv(path, data)
        if plain is not None:
            names, values = plain
            index = {s: i for i, s in enumerate(names)}
            return names, lambda name: values[:, index[name]], values.shape[0]
    import pandas as pd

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
                df = pd.read_csv(src(), header=0, index_col=False, low_memory=False, **_csv_float_kw())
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


def _to_float(s) -> tuple[np.ndarray | None, int | None]:
    """(values, None) or (None, index of the first non-numeric entry) of a column: a float array from
    numpy's path as it is, a pandas Series judged."""
    if isinstance(s, np.ndarray) and s.dtype == np.float64:
        return s, None
    import pandas as pd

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
            with open(path, "rb") as fh:
                cols = [c.strip() for c in fh.readline().decode("utf-8").split(",")]
                if TIME_COLUMN not in cols:
                    return None
                j = cols.index(TIME_COLUMN)
                rows = [ln for ln in (fh.readline() for _ in range(2000)) if ln.strip()]
            t = np.array([float(ln.split(b",")[j]) for ln in rows])  # anything unexpected: None below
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
        return median(d), float(t_last - t[0])
    except Exception:
        return None
