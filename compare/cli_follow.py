"""``northbench align --follow SOURCE``: live alignment on a CSV stream (stdin or a file being written).

The opening ``--warmup`` seconds are checked as a whole log is (scenarios.logstream); the noise model
comes from ``--grade``/``--noise`` or is measured on that window. Then every complete bin goes into the
estimator's follower (estimators.streaming) as it arrives; every ``--every`` seconds of data a status
line (or, with ``--json-lines``, one JSON object with the keys of ``align --json``; with ``--json``
nothing but the final object) reports heading ± σ.
``--until-sigma`` stops as soon as the heading σ reaches it and prints the final JSON. End of input or
SIGINT prints the last estimate and exits 0; bad data mid-stream print the estimate so far, then the
one-line error naming the line, and exit 2.
"""

from __future__ import annotations

import json
import signal
import sys

import numpy as np

from .cli import EXIT_USAGE, CLIError
from .cli_align import _align_sensor, _warn, align_estimator, print_text, result_document

EXIT_NOT_REACHED = 1  # --until-sigma: the stream ended (or was interrupted) before the σ was reached
CONVERGED_DEG = 1.0  # the status line says "determined" once the initial-heading 1σ is below this


def _observability(res: dict) -> str:
    from .cli_align import UNOBSERVABLE_DEG

    s0 = res["initial_heading_sigma_deg"]
    if s0 is None or s0 > UNOBSERVABLE_DEG:
        return "not observable yet"
    return "determined" if s0 <= CONVERGED_DEG else "converging"


def _status(res: dict) -> str:
    def pm(v, s):
        return f"{v:9.4f} ± {s:.4g} deg" if s is not None else f"{v:9.4f} ± inf deg"

    return (
        f"t = {res['time_s']:10.3f} s  heading {pm(res['heading_deg'], res['heading_sigma_deg'])}  "
        f"initial {pm(res['initial_heading_deg'], res['initial_heading_sigma_deg'])}  {_observability(res)}"
    )


class _Interrupt:
    """SIGINT while the estimator is computing is deferred to the next safe point (so the last
    estimate is taken from a consistent state); while waiting for data it interrupts at once."""

    def __init__(self):
        self.computing = False
        self.pending = False
        self._old = None

    def __enter__(self):
        self._old = signal.signal(signal.SIGINT, self._handler)
        return self

    def __exit__(self, *exc):
        signal.signal(signal.SIGINT, self._old)

    def _handler(self, signum, frame):
        if self.computing:
            self.pending = True
        else:
            raise KeyboardInterrupt

    def compute(self):
        return _Computing(self)


class _Computing:
    def __init__(self, owner: _Interrupt):
        self.owner = owner

    def __enter__(self):
        self.owner.computing = True

    def __exit__(self, *exc):
        self.owner.computing = False
        if self.owner.pending and exc[0] is None:
            raise KeyboardInterrupt


def follow_command(a) -> int:
    from northbench.estimators.base import UnsupportedInput
    from northbench.estimators.streaming import make_follower, streamable
    from northbench.scenarios.logformat import LogError
    from northbench.scenarios.logstream import LogStream

    if a.idle is not None and a.follow == "-":
        raise CLIError("align: --idle applies to a followed file; stdin ends at end of input")
    name, est = align_estimator(a)
    why = streamable(est)
    if why:
        raise CLIError(f"align --follow: {why}")
    stream = LogStream(
        a.follow, frame=a.frame, increments=a.increments, gyro_units=a.gyro_units, time_units=a.time_units,
        warmup_s=a.warmup, idle_s=a.idle, on_warning=_warn,
    )
    source = stream.name
    first = stream.first()  # a LogError here is a one-line refusal (compare.cli), nothing estimated yet
    sensor = _align_sensor(a, first)
    try:
        follower = make_follower(est, np.radians(a.latitude), sensor, first)
    except UnsupportedInput as err:
        raise CLIError(f"{source}: {name}: {err}") from None
    comp = est.get_params().get("compensation")
    model_err = None if comp == "zeroth" else 0.0  # (the zeroth-order term needs the whole record: not estimated live)

    def document(snap):
        return result_document(a, name, est, snap.last(), sensor, model_err or 0.0, False) | {"model_error_deg": model_err}

    last = None  # the last answer, as a document
    shown_at = None
    next_update = float(first.time[0]) + a.every
    fault = None
    with _Interrupt() as intr:
        try:
            with intr.compute():
                snap, seen = follower.snapshot(), follower.nodes()
            for chunk in stream.chunks():
                i = 0
                while i < chunk.n:  # the chunk goes in up to the next update time, then to the node after it
                    j = i + follower.to_next_node()
                    if a.until_sigma is None:  # (with --until-sigma every node is looked at)
                        k = int(np.searchsorted(chunk.time, next_update))
                        j = k if k > i else j
                    piece, i = _part(chunk, i, min(j, chunk.n)), min(j, chunk.n)
                    t_data = float(piece.time[-1])
                    want = t_data >= next_update
                    with intr.compute():
                        follower.push(piece)
                        if follower.nodes() == seen or not (want or a.until_sigma is not None):
                            continue
                        snap, seen = follower.snapshot(), follower.nodes()
                    if snap is None:
                        continue
                    last = document(snap)
                    if want:
                        while next_update <= t_data:
                            next_update += a.every
                        _emit(a, last)
                        shown_at = last["time_s"]
                    sigma = last["heading_sigma_deg"]
                    if a.until_sigma is not None and sigma is not None and sigma <= a.until_sigma:
                        if not (a.json_lines and shown_at == last["time_s"]):  # (a JSON line already says it)
                            print(json.dumps(last), flush=True)
                        return 0
        except LogError as err:
            fault = err
        except KeyboardInterrupt:
            pass
        finally:
            stream.close()
        with intr.compute():
            snap = follower.snapshot()
        if snap is not None:
            last = document(snap)
    if last is None:
        if fault is not None:
            raise CLIError(str(fault)) from None
        raise CLIError(f"{source}: the stream ended before the first complete bin; nothing estimated")
    if a.json_lines:
        if shown_at != last["time_s"]:
            _emit(a, last)
    elif a.json or a.until_sigma is not None:
        print(json.dumps(last), flush=True)
    else:
        print_text(source, last)
    if fault is not None:
        print(f"northbench: error: {' '.join(str(fault).split())}", file=sys.stderr, flush=True)
        return EXIT_USAGE
    if a.until_sigma is not None:  # the data ended first
        print(f"northbench: the heading 1-sigma did not reach {a.until_sigma:g} deg before the end of {source}", file=sys.stderr, flush=True)
        return EXIT_NOT_REACHED
    return 0


def _part(chunk, i: int, j: int):
    from northbench.scenarios.record import ImuRecord

    if i == 0 and j == chunk.n:
        return chunk
    return ImuRecord(chunk.time[i:j], chunk.gyro[i:j], chunk.accel[i:j], chunk.gyro_axes, chunk.accel_axes, chunk.meta)


def _emit(a, res: dict) -> None:
    if a.json_lines:
        print(json.dumps(res), flush=True)
    elif not a.json:  # --json: one object at the end, nothing before it
        print(_status(res), flush=True)
