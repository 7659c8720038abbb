"""The input of a live IMU log (scenarios.logstream): stdin, a named pipe, or a CSV file still being
written and followed like ``tail -f``.

Bytes only: :class:`LineInput` buffers what arrives and hands it out as blocks of complete lines
(each ending with LF) with the input line number of the first (1-based, the header being line 1,
blank lines included). What the lines hold is read by scenarios.logfields and checked by
scenarios.logstream.
"""

from __future__ import annotations

import io
import os
import select
import stat
import sys
import time as _time
from collections.abc import Callable

import numpy as np

from .logformat import LogError, _fail

READ_BYTES = 65536  # one read of stdin (read1: whatever has arrived, up to this)
DRAIN_BYTES = 1 << 20  # data already waiting are read on up to this before a chunk is cut
WAIT_FOR_FILE_S = 10.0  # a followed file that does not exist yet is waited for this long (or idle_s)


class LineInput:
    """The lines of ``source`` (``"-"``: stdin; else a path) as they arrive; ``name`` names it in
    messages. idle_s, poll_s: as for ``LogStream``. ``warn``: the warning callback (a followed file's
    unfinished last line when it goes idle)."""

    def __init__(self, source: str, name: str, *, idle_s: float | None, poll_s: float, warn: Callable[[str], None]):
        self.source = source
        self.name = name
        self.idle_s = idle_s
        self.poll_s = poll_s
        self._warn = warn
        self._fh = None
        self._owns = False
        self._tail = False  # a regular file: polled, ends after idle_s
        self.eof = False
        self._last_data = 0.0
        self._ident: tuple[int, int] | None = None
        self.buf = b""  # input not yet consumed, from the start of line self.line
        self.line = 1

    def open(self) -> None:
        if self._fh is not None:
            return
        if self.source == "-":
            if sys.stdin is None:
                raise _fail(self.name, "no standard input; expected CSV lines on stdin")
            self._fh = sys.stdin.buffer
            self._tail = False
        else:
            path = self.source
            wait = self.idle_s if self.idle_s is not None else WAIT_FOR_FILE_S
            deadline = _time.monotonic() + wait
            while not os.path.exists(path):
                if _time.monotonic() >= deadline:
                    raise _fail(path, f"file not found (waited {wait:g} s for it to appear); expected a CSV log being written, or '-' for stdin")
                _time.sleep(self.poll_s)
            if os.path.isdir(path):
                raise _fail(path, "a directory, not a regular file; expected a CSV log being written, or '-' for stdin")
            try:
                fh = open(path, "rb", buffering=0)  # noqa: SIM115 - closed by close()
            except OSError as e:
                raise _fail(path, f"cannot be opened ({e.strerror or type(e).__name__}); expected a readable CSV log") from None
            self._fh, self._owns = fh, True
            st = os.fstat(fh.fileno())
            self._tail = stat.S_ISREG(st.st_mode)  # a named pipe is read like stdin
            self._ident = (st.st_dev, st.st_ino)
        self._last_data = _time.monotonic()

    def _ready(self) -> bool:
        """More data are waiting on stdin / a pipe (False where that cannot be asked)."""
        try:
            return bool(select.select([self._fh], [], [], 0)[0])
        except (OSError, ValueError, TypeError, io.UnsupportedOperation):
            return False

    def _read_stream(self) -> bytes:
        read1 = getattr(self._fh, "read1", None)
        return read1(READ_BYTES) if read1 is not None else self._fh.read(READ_BYTES)

    def fill(self) -> None:
        """Append the next bytes of the input to the buffer: blocks (a file: polls) until some
        arrive; sets the end of input (stdin's end of file; a file idle for idle_s)."""
        if self.eof:
            return
        if not self._tail:
            parts, size = [], 0
            while True:
                data = self._read_stream()
                if not data:
                    self.eof = True
                    break
                parts.append(data)
                size += len(data)
                if size >= DRAIN_BYTES or not self._ready():
                    break
            self.buf += b"".join(parts)
            return
        while True:
            data = self._fh.read(DRAIN_BYTES)
            if data:
                self._last_data = _time.monotonic()
                self.buf += data
                return
            self._check_same_file()
            if self.idle_s is not None and _time.monotonic() - self._last_data >= self.idle_s:
                self.eof = True
                return
            _time.sleep(self.poll_s)

    def _check_same_file(self) -> None:
        try:
            st = os.stat(self.source)
        except OSError:
            return  # removed: what was written stays readable; idle_s ends it
        pos = self._fh.tell()
        if (st.st_dev, st.st_ino) != self._ident or st.st_size < pos:
            raise LogError(
                f"{self.name} line {self.line}: the file was replaced or truncated while it was followed (at byte {pos}); "
                "expected a file that is only appended to"
            )

    def take(self, limit: int) -> tuple[bytes, int]:
        """Up to ``limit`` complete lines from the buffer (ending with LF) and their first line
        number; at the end of stdin an unterminated last line counts as complete (a followed file's, at
        idle, is dropped with a warning: its writer stopped inside it)."""
        buf = self.buf
        if self.eof and buf and not buf.endswith(b"\n"):
            if self._tail:  # a followed file gone idle mid-line: its writer stopped inside a row, not after it
                line = self.line + buf.count(b"\n")
                self._warn(f"line {line}: an unfinished last line when the file went idle; not used")
                buf = self.buf = buf[: buf.rfind(b"\n") + 1]
            else:
                buf = self.buf = buf + b"\n"
        count = buf.count(b"\n")
        if count == 0:
            return b"", self.line
        if count <= limit:
            cut = buf.rindex(b"\n") + 1
        else:
            cut = int(np.flatnonzero(np.frombuffer(buf, dtype=np.uint8) == 10)[limit - 1]) + 1
            count = limit
        first = self.line
        self.buf, self.line = buf[cut:], first + count
        return buf[:cut], first

    def unread(self, block: bytes, first_line: int) -> None:
        """Put ``block`` (whose first line is ``first_line``) back in front of the buffer."""
        self.buf = block + self.buf
        self.line = first_line

    def close(self) -> None:
        """Close a followed file (stdin is left open)."""
        if self._owns and self._fh is not None:
            self._fh.close()
        self._fh, self._owns = None, False
