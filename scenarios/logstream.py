"""A live IMU log: CSV lines on stdin, or a CSV file still being written and followed like ``tail -f``.

The text is the CSV that ``write_log`` writes (scenarios.logformat): a header line naming the columns
(any order, extra columns ignored, an entirely empty column an absent axis), then one sample a line.
:class:`LogStream` reads it in two parts:

- ``first()``: the warm-up window, the first ``warmup_s`` seconds of data (or all of them if the input
  ends sooner), read and checked exactly as ``read_log`` reads and checks a file holding those lines
  (the same parser and the same column-level checks, ``scenarios.logio._check_table``: units,
  increments, frame, gravity against the frame, time, plausibility warnings). Its errors are
  read_log's, prefixed by the stream's ``name`` ("stdin" or the path).
- ``chunks()``: the samples after it, as they arrive, as FRD ``ImuRecord`` s in s, rad/s and m/s²
  with the warm-up's axes; the sample period is the warm-up's median period (``period``). Each chunk
  is parsed at once with numpy. A bad line raises :class:`LogError` with the one-line message
  ``"<name> line <N>: <what is wrong>; expected <what>"`` (N counts input lines from 1, the header
  being line 1, blank lines included) — but only after every valid sample before it was yielded:
  the chunk is cut at the bad line, yielded, and the error raised on the next call.

The values are those ``read_log`` gives on the whole text, bit for bit (a row's increment period is
its time minus the previous row's, across chunks as within them), except the warm-up's first row of
an increments log, whose period is the warm-up's median interval, not the whole file's. Quoted CSV
fields are not supported after the warm-up window.

The bytes come through scenarios.logtail (stdin, a pipe or a followed file, cut into numbered lines)
and the lines' fields are read by scenarios.logfields; this module checks them and makes the records.
"""

from __future__ import annotations

import bisect
import math
import os
from collections.abc import Callable, Iterator

import numpy as np

from .logfields import _header_names, _lines, _no_blank, _to_float, _tokens
from .logformat import (
    ACCEL_COLUMNS,
    COLUMNS,
    GYRO_COLUMNS,
    TIME_COLUMN,
    LogError,
    _fail,
)
from .logio import (
    BURST_FACTOR,
    GAP_FACTOR,
    _check_table,
    _options,
    _rates_frd,
    _t,
    _warner,
)
from .logparse import _read_table
from .logtail import LineInput
from .record import ImuRecord

__all__ = ["LogError", "LogStream"]

WARMUP_MAX_ROWS = 4_000_000  # the warm-up window ends here even if its time span is short


class LogStream:
    """A CSV IMU log read as it arrives: ``"-"`` (stdin) or the path of a file still being written.

    frame, increments, gyro_units, time_units, on_warning: as for ``read_log``.
    warmup_s: seconds of data (file time, after ``time_units``) in the warm-up window ``first()``
        checks as a whole: it ends at the first row at least ``warmup_s`` after the first row.
    idle_s: a followed file ends after this many seconds without new data (None: never; the caller
        interrupts). stdin (or a named pipe) ends at its end of file.
    poll_s: how long a followed file is waited on between reads when it has no new data.

    Raises LogError at construction for a Parquet source or an unknown frame or unit.
    """

    def __init__(
        self,
        source: str,
        *,
        frame: str | None = None,
        increments: bool = False,
        gyro_units: str = "rad/s",
        time_units: str | None = None,
        warmup_s: float = 10.0,
        idle_s: float | None = None,
        poll_s: float = 0.05,
        on_warning: Callable[[str], None] | None = None,
    ):
        source = os.fspath(source)
        self.source = source
        self.name = "stdin" if source == "-" else source
        if source != "-" and os.path.splitext(source)[1].lower() in (".parquet", ".pq"):
            raise _fail(self.name, "--follow reads CSV text; a Parquet log cannot be read while it is written: expected a CSV file or '-' (stdin), or align the Parquet file without --follow")
        if not (isinstance(warmup_s, (int, float)) and math.isfinite(warmup_s) and warmup_s > 0):
            raise _fail(self.name, f"warm-up {warmup_s!r}; expected a positive number of seconds")
        if idle_s is not None and not (isinstance(idle_s, (int, float)) and idle_s >= 0):
            raise _fail(self.name, f"idle time {idle_s!r}; expected a number of seconds >= 0 or None")
        if not (isinstance(poll_s, (int, float)) and poll_s > 0):
            raise _fail(self.name, f"poll interval {poll_s!r}; expected a positive number of seconds")
        self._opts = _options(self.name, frame=frame, increments=increments, gyro_units=gyro_units, time_units=time_units, allow_long=False)
        self._warn = _warner(self.name, on_warning, stacklevel=5)  # warn ← _check_table ← _first ← first ← caller
        self.warmup_s = float(warmup_s)
        self.idle_s = None if idle_s is None else float(idle_s)
        self.poll_s = float(poll_s)
        self._in = LineInput(source, self.name, idle_s=self.idle_s, poll_s=self.poll_s, warn=self._warn)
        self._warm: ImuRecord | None = None
        self._error: LogError | None = None
        self._n = 0  # samples handed out (warm-up included)
        self._runs_s: list[int] = []  # sample index → input line: runs of consecutive lines
        self._runs_l: list[int] = []
        self.period = float("nan")  # the warm-up's median sample period (s), after first()

    def close(self) -> None:
        """Close a followed file (stdin is left open)."""
        self._in.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ---------------------------------------------------------------------------------------------
    # the warm-up window

    def first(self) -> ImuRecord:
        """The warm-up window, checked as read_log checks a file of those lines; blocks until
        ``warmup_s`` seconds of data have arrived or the input ends. The same record on every call."""
        if self._warm is not None:
            return self._warm
        if self._error is not None:
            raise self._error
        try:
            return self._first()
        except LogError as e:
            self._error = e
            raise

    def _first(self) -> ImuRecord:
        self._in.open()
        window: list[bytes] = []
        # the header: the first non-blank line
        header = None
        while header is None:
            block, _ = self._in.take(1)
            if not block:
                if self._in.eof:
                    break
                self._in.fill()
                if self._in.line == 1 and self._in.buf.startswith(b"PAR1"):
                    raise _fail(self.name, "--follow reads CSV text; this is a Parquet file: expected CSV lines, or align the Parquet file without --follow")
                continue
            window.append(block)
            if block.strip():
                header = block
        names = _header_names(header) if header is not None else []
        if header is not None and all(c in names for c in COLUMNS):
            self._collect(window, len(names), names.index(TIME_COLUMN))
        data = b"".join(window)
        names, get, n = _read_table(self.name, "csv", data=data)
        rec = _check_table(self.name, names, get, n, self._opts, self._warn, "csv")
        self._nfields = len(names)
        self._cols = [names.index(c) for c in COLUMNS]
        perm = self._opts.perm
        self._raw_gyro_axes = np.array([rec.gyro_axes[p] for p in perm])  # the axis map is an involution
        self._raw_accel_axes = np.array([rec.accel_axes[p] for p in perm])
        self.period = rec.dt
        self._prev_t = float(rec.time[-1])
        self._meta = dict(rec.meta)
        # the input line of each warm-up sample
        blank = _lines(data)[3] if data else np.zeros(0, dtype=bool)
        lines = np.flatnonzero(~blank)[1:] + 1  # after the header
        self._add_runs(lines[:n])
        self._n = n
        self._warm = rec
        return rec

    def _collect(self, window: list[bytes], nfields: int, jt: int) -> None:
        """Append the warm-up's lines to ``window``: up to the first row ``warmup_s`` after the first
        row, or the first line that cannot belong to a valid log (read_log then names it), or the
        end of input. Lines after it are left in the buffer."""
        tscale = self._opts.tscale
        t0 = prev = None
        rows = 0
        while True:
            block, first = self._in.take(1 << 30)
            if not block:
                if self._in.eof:
                    return
                self._in.fill()
                continue
            starts, ends, fields, blank = _lines(block)
            data = ~blank
            bad = np.flatnonzero(data & (fields != nfields))
            stop = int(bad[0]) if bad.size else None  # a line of the wrong width ends the window
            upto = len(ends) if stop is None else stop
            idx = np.flatnonzero(data[:upto])
            if idx.size:
                sub = _no_blank(block[: int(ends[upto - 1]) + 1], starts[:upto], ends[:upto], blank[:upto])
                t, brow, _ = _to_float(_tokens(sub, nfields, [jt]), b"_" in sub)
                t = t[:, 0] if brow is None else t[:brow, 0]
                if tscale != 1.0:
                    t = t * tscale
                if t0 is None and t.size:
                    t0 = t[0]
                if t.size:
                    with np.errstate(all="ignore"):
                        d = np.diff(np.concatenate(([t[0] if prev is None else prev], t)))
                        if prev is None:
                            d[0] = 1.0
                        done = ~np.isfinite(t) | ~(d > 0) | (t - t0 >= self.warmup_s)
                    k = np.flatnonzero(done)
                    if k.size or brow is not None:
                        r = int(k[0]) if k.size else int(brow)
                        if brow is not None:
                            r = min(r, int(brow))
                        stop = int(idx[r])
                    elif rows + t.size >= WARMUP_MAX_ROWS:
                        stop = int(idx[WARMUP_MAX_ROWS - rows - 1])
                    else:
                        prev = t[-1]
                        rows += t.size
                elif brow is not None:
                    stop = int(idx[0])
            if stop is None:
                window.append(block)
                continue
            cut = int(ends[stop]) + 1
            window.append(block[:cut])
            self._in.unread(block[cut:], first + stop + 1)
            return

    # ---------------------------------------------------------------------------------------------
    # after the warm-up

    def chunks(self, max_rows: int = 100_000) -> Iterator[ImuRecord]:
        """The samples after the warm-up window as they arrive, at most ``max_rows`` lines a chunk:
        FRD ImuRecords in s, rad/s, m/s² with the warm-up's axes. Ends at the end of input. A bad
        line raises LogError after the valid samples before it were yielded."""
        if self._warm is None:
            raise RuntimeError("LogStream.chunks(): call first() before chunks()")
        if not (isinstance(max_rows, (int, np.integer)) and max_rows >= 1):
            raise ValueError(f"max_rows {max_rows!r}; expected a positive integer")
        while True:
            if self._error is not None:
                raise self._error
            block, first = self._in.take(int(max_rows))
            if not block:
                if self._in.eof:
                    return
                try:
                    self._in.fill()
                except LogError as e:
                    self._error = e
                    raise
                continue
            rec, err = self._chunk(block, first)
            if err is not None:
                self._error = err
            if rec is not None:
                yield rec
            if err is not None:
                raise err

    def _chunk(self, block: bytes, first_line: int) -> tuple[ImuRecord | None, LogError | None]:
        """The valid samples of ``block`` up to its first bad line, and the error of that line."""
        name, nf = self.name, self._nfields
        starts, ends, fields, blank = _lines(block)
        data = ~blank
        wrong = np.flatnonzero(data & (fields != nf))
        upto = int(wrong[0]) if wrong.size else len(ends)
        err = None
        if wrong.size:
            k = int(wrong[0])
            err = LogError(f"{name} line {first_line + k}: {int(fields[k])} fields, the header has {nf}; expected {nf} comma-separated fields (the header's columns)")
        idx = np.flatnonzero(data[:upto])  # the line (within the block) of each row
        if idx.size == 0:
            return None, err
        sub = _no_blank(block[: int(ends[upto - 1]) + 1], starts[:upto], ends[:upto], blank[:upto])
        raw = _tokens(sub, nf, self._cols)
        vals, brow, bcol = _to_float(raw, b"_" in sub)
        line = first_line + idx
        if brow is not None:
            shown = repr(raw[brow, bcol].decode("utf-8", "replace").strip())[:40]
            err = LogError(f"{name} line {line[brow]}: column {COLUMNS[bcol]!r}: non-numeric value {shown}; expected a number")
            vals, line = vals[:brow], line[:brow]
        r, msg = self._first_bad(vals, line)
        if msg is not None:
            err = LogError(msg)
            vals, line = vals[:r], line[:r]
        if vals.shape[0] == 0:
            return None, err
        return self._record(vals, line), err

    def _first_bad(self, vals: np.ndarray, line: np.ndarray) -> tuple[int, str | None]:
        """(row, message) of the first row that breaks the NaN rules or the time rules, or (n, None)."""
        n = vals.shape[0]
        if n == 0:
            return 0, None
        name, dt = self.name, self.period
        tscale = self._opts.tscale
        with np.errstate(all="ignore"):
            t = vals[:, 0] * tscale if tscale != 1.0 else vals[:, 0]
            sensors = vals[:, 1:]
            present = np.concatenate([self._raw_gyro_axes, self._raw_accel_axes])
            nan = np.isnan(sensors)
            inf = np.isinf(vals)
            tnan = np.isnan(t)
            nan_present = (nan & present).any(axis=1)
            in_absent = (~nan & ~present).any(axis=1)
            d = np.diff(np.concatenate(([self._prev_t], t)))
            nonpos = ~(d > 0)
            gap = d > GAP_FACTOR * dt
            burst = d < BURST_FACTOR * dt
        bad = inf.any(axis=1) | tnan | nan_present | in_absent | nonpos | gap | burst
        if not bad.any():
            return n, None
        r = int(np.flatnonzero(bad)[0])
        where = f"{name} line {line[r]}"
        tp = float(self._prev_t) if r == 0 else float(t[r - 1])
        lp = self._last_line() if r == 0 else int(line[r - 1])
        at = f" (t={_t(t[r])} s)" if math.isfinite(t[r]) else ""
        if inf[r].any():
            j = int(np.flatnonzero(inf[r])[0])
            return r, f"{where}: column {COLUMNS[j]!r}{at if j else ''}: value {float(vals[r, j])!r}; expected a finite number"
        if tnan[r]:
            return r, f"{where}: column 'time': empty/NaN; expected a time in s in every row"
        cols = GYRO_COLUMNS + ACCEL_COLUMNS
        if nan_present[r]:
            j = int(np.flatnonzero(nan[r] & present)[0])
            return r, (
                f"{where}: column {cols[j]!r}{at}: empty/NaN in an axis present in the warm-up window; "
                "expected a number in every row of a present axis"
            )
        if in_absent[r]:
            j = int(np.flatnonzero(~nan[r] & ~present)[0])
            return r, (
                f"{where}: column {cols[j]!r}{at}: value {float(sensors[r, j])!r} in an axis absent from the warm-up "
                "window (an entirely empty column there); expected an empty field"
            )
        if nonpos[r]:
            kind = "duplicated time" if d[r] == 0 else "time goes backwards"
            return r, f"{where}: column 'time': t={_t(t[r])} s after t={_t(tp)} s on line {lp} ({kind}); expected strictly increasing time"
        if gap[r]:
            return r, (
                f"{where}: column 'time'{at}: gap of {d[r]:.6g} s after t={_t(tp)} s on line {lp}, {d[r] / dt:.3g} × the "
                f"warm-up's median sample period {dt:.6g} s (limit {GAP_FACTOR:g}×); expected near-uniform sampling "
                "(split the log or fill the gap)"
            )
        return r, (
            f"{where}: column 'time'{at}: interval {d[r]:.6g} s after t={_t(tp)} s on line {lp} is {d[r] / dt:.3g} × the "
            f"warm-up's median sample period {dt:.6g} s (limit {BURST_FACTOR:g}×): irregular sampling (burst); "
            "expected near-uniform sampling"
        )

    def _record(self, vals: np.ndarray, line: np.ndarray) -> ImuRecord:
        tscale = self._opts.tscale
        time = vals[:, 0] * tscale if tscale != 1.0 else vals[:, 0].copy()
        per = None
        if self._opts.increments:
            per = np.diff(np.concatenate(([self._prev_t], time)))
        gyro, accel, _, _ = _rates_frd(
            vals[:, 1:4], vals[:, 4:7], tuple(self._raw_gyro_axes), tuple(self._raw_accel_axes), per, self._opts
        )
        self._prev_t = float(time[-1])
        self._add_runs(line)
        self._n += time.size
        meta = dict(self._meta, first_line=int(line[0]))
        return ImuRecord(time, gyro, accel, self._warm.gyro_axes, self._warm.accel_axes, meta)

    # ---------------------------------------------------------------------------------------------
    # sample → line

    def _add_runs(self, lines: np.ndarray) -> None:
        if lines.size == 0:
            return
        start = self._n
        brk = np.flatnonzero(np.diff(lines) != 1) + 1
        if not self._runs_s or self._last_line() + 1 != lines[0]:
            self._runs_s.append(start)
            self._runs_l.append(int(lines[0]))
        for b in brk:  # one a blank line skipped
            self._runs_s.append(start + int(b))
            self._runs_l.append(int(lines[b]))
        self._last = int(lines[-1])

    def _last_line(self) -> int:
        return self._last if self._runs_s else 1

    def line_of(self, sample_index: int) -> int:
        """The input line (1-based, the header is line 1) of sample ``sample_index`` (0 = the warm-up
        window's first sample, counting on through the chunks)."""
        k = int(sample_index)
        if not 0 <= k < self._n:
            raise IndexError(f"sample {sample_index} not read yet ({self._n} samples so far)")
        i = bisect.bisect_right(self._runs_s, k) - 1
        return self._runs_l[i] + (k - self._runs_s[i])

    @property
    def samples(self) -> int:
        """Samples read so far: the warm-up window and the chunks yielded."""
        return self._n
