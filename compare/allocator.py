"""Allocator thresholds for numpy-heavy work in processes that also run gtsam (glibc only).

numpy allocates a fresh array for most intermediate results; the estimators make hundreds of
temporaries of 0.1–5 MB per run. With glibc's defaults, once gtsam's allocations have fragmented the
heap, such arrays keep landing in fresh mmaps (or in heap top that is trimmed and regrown) and are
page-faulted in again on every use (benchmarks/RESULTS.md has what the thresholds below save). Dask's
nanny makes it worse: it starts workers with MALLOC_TRIM_THRESHOLD_=65536, which also freezes the mmap
threshold at 128 KiB.

``tune()`` raises the mmap threshold to glibc's 64-bit maximum (32 MiB) and the trim threshold to
64 MiB, once per process. Called by the CLI and by every campaign worker; a library user may call it.
Memory is still returned to the OS when a process's free heap top exceeds 64 MiB, and arrays above
32 MiB are still mmapped, so a campaign's peak memory stays flat (benchmarks/campaigns.py).
"""

from __future__ import annotations

import sys

MMAP_THRESHOLD = 32 * 1024 * 1024
TRIM_THRESHOLD = 64 * 1024 * 1024
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
_done = False


def tune() -> bool:
    """Set the thresholds in this process; True if glibc accepted them (False elsewhere)."""
    global _done
    if _done:
        return True
    if not sys.platform.startswith("linux"):
        return False
    try:
        import ctypes

        libc = ctypes.CDLL("libc.so.6")
        ok = bool(libc.mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and bool(libc.mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD))
    except (OSError, AttributeError):
        return False
    _done = ok
    return ok
