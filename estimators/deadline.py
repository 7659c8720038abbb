"""A deadline for an estimator run: stop with a one-line message instead of running for ever.

``run_deadline(seconds, what)`` is a context manager that raises :class:`DeadlineExceeded` inside
its block once the process has spent ``seconds`` of CPU time in it. CPU time, not wall time: on a
loaded machine a run that waits for a core is not a run that costs too much. It uses ``SIGPROF`` /
``setitimer(ITIMER_PROF)``, so it can
interrupt only in the main thread of a process on a POSIX system; anywhere else (a worker thread,
Windows) it does nothing and the block runs to completion. The exception is raised between Python
bytecodes, so a single long call into compiled code is interrupted when that call returns. Where the
raise lands in code that cannot pass it on (a garbage-collector callback, a ``__del__``: Python
reports it as unraisable and goes on), the timer fires again after another ``seconds`` of CPU time,
until the block has ended.

``expected_seconds(n_samples, duration_s, bin_s)`` is a generous bound on a run's CPU time for a
record's size, to be passed as the deadline.
"""

from __future__ import annotations

import contextlib
import math
import signal
import threading
from typing import Iterator

__all__ = ["DeadlineExceeded", "run_deadline", "expected_seconds", "SAFETY_FACTOR"]

# per-unit costs of one estimator run, deliberately on the slow side of the built-in estimators
CONSTANT_S = 2.0  # imports, graph set-up, the heading search's fixed part
PER_SAMPLE_S = 2e-5  # vectorised preintegration / validation per IMU sample
PER_BIN_S = 5e-3  # one factor (smoothers) or one filter step, its linearisation and its share of the solves
SAFETY_FACTOR = 30.0  # a loaded shared machine, a slow plug-in and Python-level loops stay inside it


class DeadlineExceeded(Exception):
    """An estimator run took longer than its deadline; the message is one line. Not a RuntimeError: the
    estimators catch gtsam's and scipy's RuntimeErrors (a singular marginal, a failed factorisation), and
    a deadline that fires inside one of those calls must still stop the run."""


def expected_seconds(n_samples: int, duration_s: float, bin_s: float | None = None) -> float:
    """A generous CPU-time bound (s) for one estimator run on a record of ``n_samples`` over
    ``duration_s`` seconds with preintegral bins of ``bin_s`` seconds (None or 0: one step per
    sample, as a filter takes).

    Cost model: a constant, a per-sample cost (every sample is read and preintegrated once) and a
    per-bin cost (every bin is a factor or a filter step, linearised at each iteration); the sum is
    multiplied by ``SAFETY_FACTOR`` so that an honest run on a busy machine never reaches it, while a
    run on nonsense (a time column in ms makes a 5-minute record 3.5 days of one-second bins) stops
    in a bounded multiple of what its size should cost.
    """
    n = max(int(n_samples), 0)
    T = max(float(duration_s), 0.0)
    bins = T / bin_s if bin_s and bin_s > 0 else float(n)
    bins = min(bins, float(n)) if n else bins  # a bin holds at least one sample
    return SAFETY_FACTOR * (CONSTANT_S + PER_SAMPLE_S * n + PER_BIN_S * bins)


def _can_interrupt() -> bool:
    return hasattr(signal, "setitimer") and hasattr(signal, "SIGPROF") and threading.current_thread() is threading.main_thread()


@contextlib.contextmanager
def run_deadline(seconds: float, what: str) -> Iterator[None]:
    """Raise DeadlineExceeded in the block after ``seconds`` (s) of the process's CPU time; ``what`` names the run
    in the message ("isam2 on log.csv"). Off the main thread (or without SIGPROF) it does nothing.
    A timer already set by the caller is restored on exit (less the time spent inside)."""
    if not (_can_interrupt() and math.isfinite(seconds) and seconds > 0):
        yield
        return

    active, fired = [True], [0]

    def on_alarm(signum, frame):
        if not active[0]:
            return
        fired[0] += 1
        raise DeadlineExceeded(
            f"{what}: stopped after {seconds * fired[0]:.3g} s of CPU time, {SAFETY_FACTOR:g}× the time expected for a record of this size; "
            "the record is probably not what it claims (check its time units and rate), or run it with a faster estimator"
        )

    old_handler = signal.signal(signal.SIGPROF, on_alarm)
    old_delay, old_interval = signal.setitimer(signal.ITIMER_PROF, seconds, seconds)  # again, if swallowed
    import time

    t0 = time.process_time()
    try:
        yield
    finally:
        active[0] = False
        signal.setitimer(signal.ITIMER_PROF, 0)
        signal.signal(signal.SIGPROF, old_handler)
        if old_delay > 0:
            left = old_delay - (time.process_time() - t0)
            signal.setitimer(signal.ITIMER_PROF, max(left, 1e-3), old_interval)
