"""Writes that are all or nothing: a temporary file in the target's directory, fsync, ``os.replace``.

On any failure the target is left as it was and the temporary file is removed. The temporary file is
named ``.<target name>.<random>.<pid>.tmp``: a cleaner can tell a live writer's file from the left-over
of a killed one (compare.store). An OSError on writing is raised as :class:`WriteError`, whose one-line
message names the target, not the temporary file. A new file gets the permissions ``open`` would give
it; a replaced file keeps its own.
"""

from __future__ import annotations

import contextlib
import os
import stat
import tempfile
from collections.abc import Iterator
from typing import Any

__all__ = ["WriteError", "atomic_write_bytes", "atomic_write_text"]

_UMASK = os.umask(0o022)
os.umask(_UMASK)


def _one_line(s: str) -> str:
    return " ".join(str(s).replace("\r", " ").replace("\n", " ").split())


class WriteError(OSError):
    """An OSError on writing whose one-line message names the target file, not the temporary file."""

    def __str__(self) -> str:
        return str(self.args[1]) if len(self.args) > 1 else super().__str__()


def _target_error(e: OSError, path: str, directory: str) -> WriteError:
    why = e.strerror or type(e).__name__
    if not os.path.isdir(directory):
        fix = f"the directory {directory} does not exist; create it or choose another output path"
    elif isinstance(e, PermissionError):
        fix = f"the directory {directory} is not writable; choose another output path"
    else:
        fix = "expected a writable output path"
    return WriteError(e.errno, _one_line(f"{path}: cannot write ({why}); {fix}"))


@contextlib.contextmanager
def _atomic_open(path, mode: str = "wb", **open_kw) -> Iterator[Any]:
    """Yield a file object on a temporary file next to ``path``; on success fsync and os.replace it
    onto ``path``; on any exception remove the temporary file and leave ``path`` untouched."""
    path = os.fspath(path)
    directory = os.path.dirname(os.path.abspath(path))
    try:
        fd, tmp = tempfile.mkstemp(dir=directory, prefix="." + os.path.basename(path) + ".", suffix=f".{os.getpid()}.tmp")
    except OSError as e:
        raise _target_error(e, path, directory) from None
    try:
        try:
            f = os.fdopen(fd, mode, **open_kw)
        except BaseException:
            os.close(fd)
            raise
        with f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        try:
            perms = stat.S_IMODE(os.stat(path).st_mode)
        except OSError:
            perms = 0o666 & ~_UMASK
        os.chmod(tmp, perms)
        os.replace(tmp, path)
    except BaseException as e:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if isinstance(e, OSError) and tmp in (e.filename, e.filename2):
            raise _target_error(e, path, directory) from None
        raise
    with contextlib.suppress(OSError):  # make the rename durable (best effort)
        dfd = os.open(directory, os.O_RDONLY)
        try:
            os.fsync(dfd)
        finally:
            os.close(dfd)


def atomic_write_bytes(path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (temp file in the same directory, then os.replace)."""
    with _atomic_open(path, "wb") as f:
        f.write(data)


def atomic_write_text(path, text: str, encoding: str = "utf-8") -> None:
    """Write ``text`` to ``path`` atomically; no newline translation."""
    with _atomic_open(path, "w", encoding=encoding, newline="") as f:
        f.write(text)
