"""The fields of a block of CSV lines of a live IMU log, read with numpy (scenarios.logstream).

A block is whole lines, each ending with LF, as scenarios.logtail hands them out. Here they become
line offsets, blank-line flags, the comma-separated fields, and float64 numbers read as read_log's
parser (pandas) reads them, bit for bit. Text only: the values stay in the log's own columns, units
and frame (scenarios.logformat); scenarios.logstream checks them and converts them to FRD, rad/s, m/s².
"""

from __future__ import annotations

import io

import numpy as np

_NA_TOKENS = np.array(
    [b"", b"#N/A", b"#N/A N/A", b"#NA", b"-1.#IND", b"-1.#QNAN", b"-NaN", b"-nan", b"1.#IND", b"1.#QNAN",
     b"<NA>", b"N/A", b"NA", b"NULL", b"NaN", b"None", b"n/a", b"nan", b"null"]
)  # what pandas reads as an empty entry (read_log's parser), stripped
_WS = np.array([9, 10, 13, 32], dtype=np.uint8)  # tab, LF, CR, space: a line of only these is blank


def _lines(block: bytes) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(starts, ends, fields, blank) of the lines of ``block`` (which ends with LF): byte offset of
    each line's first byte and of its LF, the number of comma-separated fields, and whether it is
    blank (whitespace only)."""
    a = np.frombuffer(block, dtype=np.uint8)
    ends = np.flatnonzero(a == 10)
    starts = np.empty_like(ends)
    starts[0] = 0
    starts[1:] = ends[:-1] + 1
    fields = np.add.reduceat((a == 44).astype(np.int32), starts) + 1
    blank = np.add.reduceat((~np.isin(a, _WS)).astype(np.int32), starts) == 0
    return starts, ends, fields, blank


def _no_blank(block: bytes, starts, ends, blank) -> bytes:
    """``block`` without its blank lines and CRs (a loop over the blank lines only)."""
    if blank.any():
        keep, pos = [], 0
        for i in np.flatnonzero(blank):
            keep.append(block[pos : starts[i]])
            pos = int(ends[i]) + 1
        keep.append(block[pos:])
        block = b"".join(keep)
    return block.replace(b"\r", b"") if b"\r" in block else block


def _tokens(block: bytes, nfields: int, cols) -> np.ndarray:
    """The fields ``cols`` of every line of ``block`` (no blank lines, CR-free, each line
    ``nfields`` fields, ending with LF) as a bytes array (rows, len(cols))."""
    flat = block[:-1].replace(b"\n", b",").split(b",")
    return np.array(flat, dtype=bytes).reshape(-1, nfields)[:, list(cols)]


def _to_float(s: np.ndarray, underscore: bool = True) -> tuple[np.ndarray, int | None, int | None]:
    """Bytes fields → float64 as read_log's parser reads them (shortest repr round trips bit for bit,
    an empty field or a pandas NA spelling is NaN). Returns (values, row, column) of the first field
    that is not a number in row-major order, or (values, None, None). ``underscore``: the text may
    hold a '_' (Python's float accepts 1_000, pandas does not)."""
    s = np.where(s == b"", b"nan", s)
    underscore = underscore and bool(np.any(np.char.find(s, b"_") >= 0))
    if not underscore:
        try:
            return s.astype(np.float64), None, None
        except ValueError:
            pass
    stripped = np.char.strip(s)
    s = np.where(np.isin(stripped, _NA_TOKENS), b"nan", s)
    out = np.empty(s.shape, dtype=np.float64)
    bad_at: tuple[int, int] | None = None
    for j in range(s.shape[1]):  # per column; a loop over the fields only where one is not a number
        col = s[:, j]
        try:
            if underscore and bool(np.any(np.char.find(col, b"_") >= 0)):
                raise ValueError
            out[:, j] = col.astype(np.float64)
            continue
        except ValueError:
            pass
        for i, tok in enumerate(col):
            try:
                if b"_" in tok:
                    raise ValueError
                out[i, j] = float(tok)
            except ValueError:
                if bad_at is None or (i, j) < bad_at:
                    bad_at = (i, j)
                break
    if bad_at is None:
        return out, None, None
    return out, bad_at[0], bad_at[1]


def _header_names(header: bytes) -> list[str]:
    """The header's column names as read_log's parser sees them ([] if it cannot be parsed:
    reading the window then names the problem)."""
    import pandas as pd

    try:
        head = pd.read_csv(io.BytesIO(header), header=None, nrows=1, dtype=str, keep_default_na=False, na_filter=False)
    except Exception:  # noqa: BLE001 - reported by the full parse of the window
        return []
    return [str(c).strip() for c in head.iloc[0].tolist()] if len(head) else []
