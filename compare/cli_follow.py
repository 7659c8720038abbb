"""``northbench align --follow SOURCE``: live alignment on a CSV stream (stdin or a file being written).

The opening ``--warmup`` seconds are checked as a whole log is (scenarios.logstream); the noise model
comes from ``--grade``/``--noise`` or is measured on that window. Later data reach the estimator's
follower (estimators.streaming) a second at a time, once ``_DataChecks`` has found them plausible (what
``align`` checks on a whole log). Every ``--every`` seconds of data a status line (or, with
``--json-lines``, one JSON object with the keys of ``align --json``; with ``--json`` nothing but the
final object) reports heading ± σ. ``--until-sigma`` stops as soon as the heading σ reaches it and
prints that answer as JSON (exit 1 if the data end or SIGINT comes first). End of input or SIGINT
prints the last estimate and exits 0; bad data or an estimator failure mid-stream print the estimate
so far, then the one-line error naming the line, and exit 2.
"""

from __future__ import annotations

import json
import signal
import sys

import numpy as np

from .cli import EXIT_USAGE, CLIError, _one_line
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
        self._old = signal.getsignal(signal.SIGINT)
        if self._old is not signal.SIG_IGN:  # (a job started with SIGINT ignored keeps ignoring it)
            signal.signal(signal.SIGINT, self._handler)
        return self

    def __exit__(self, *exc):
        if self._old is not signal.SIG_IGN:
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
            self.owner.pending = False
            raise KeyboardInterrupt


class _Stopped(Exception):
    """--until-sigma reached: the answer that reached it has been printed."""


class _Session:
    """The answers of one follow run: status lines or JSON lines every --every s of data, --until-sigma."""

    def __init__(self, a, name, est, sensor, source, t0: float, measured_on: str):
        self.a, self.name, self.est, self.sensor, self.source = a, name, est, sensor, source
        self.measured_on = measured_on  # what a measured noise model was measured on
        self.next_update = t0 + a.every
        self.last = None  # the last answer, as a document
        self.shown_at = None  # data time of the last answer printed
        self.seen = -1  # the follower's node count at the last answer

    def document(self, snap) -> dict:
        return result_document(self.a, self.name, self.est, snap.last(), self.sensor, 0.0, False, self.measured_on)

    def answer(self, follower, t_data: float, final: bool = False) -> None:
        """Take the follower's answer if it has a new one that is due (an --every mark passed, --until-sigma
        polling, or the end); print what is due; raise _Stopped once --until-sigma is reached."""
        a = self.a
        due = not final and t_data >= self.next_update  # (the final answer is printed by close)
        if follower.nodes() == self.seen or not (due or a.until_sigma is not None or final):
            return
        poll = a.until_sigma is not None and not (due or final)
        snap = follower.snapshot(cheap=poll)
        if snap is None:
            return
        doc = self.document(snap)
        sigma = doc["heading_sigma_deg"]
        reached = a.until_sigma is not None and sigma is not None and sigma <= a.until_sigma
        if poll and reached:  # a polled answer: confirmed by a full one before it is acted on
            snap = follower.snapshot()
            doc = self.document(snap)
            sigma = doc["heading_sigma_deg"]
            reached = sigma is not None and sigma <= a.until_sigma
        self.last, self.seen = doc, follower.nodes()
        if due:
            while self.next_update <= t_data:
                self.next_update += a.every
        if due or (reached and a.json_lines):
            self._print(doc)
        if reached:
            if not a.json_lines:
                print(json.dumps(doc), flush=True)
            raise _Stopped

    def _print(self, doc: dict) -> None:
        if self.a.json_lines:
            print(json.dumps(doc), flush=True)
        elif not self.a.json:  # --json: one object at the end, nothing before it
            print(_status(doc), flush=True)
        self.shown_at = doc["time_s"]

    def close(self) -> None:
        """The last answer, once: as a JSON line, the final JSON (--json, --until-sigma) or text."""
        a, doc = self.a, self.last
        if a.json_lines:
            if self.shown_at != doc["time_s"]:
                self._print(doc)
        elif a.json or a.until_sigma is not None:
            print(json.dumps(doc), flush=True)
        else:
            print_text(self.source, doc)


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
    if est.get_params().get("compensation") == "zeroth":
        raise CLIError("align --follow: --compensation zeroth is not followed live: its integration term (turn rate x bin / 2) "
                       "is judged on the whole record (align LOG does); use --compensation exact")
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
    session = _Session(a, name, est, sensor, source, float(first.time[0]), f"the first {first.duration:.3g} s of the stream")
    checks = _DataChecks(a, first, sensor, source, stream)
    try:
        checks.earth_rate(first.time, first.gyro)  # the warm-up alone, before anything is estimated
    except _DataRefused as err:
        raise CLIError(str(err)) from None
    fault = None
    ended = False  # the input ended (not interrupted, not stopped)
    with _Interrupt() as intr:
        try:
            with intr.compute():
                session.answer(follower, float(first.time[-1]))
            for chunk in stream.chunks():
                i = 0
                while i < chunk.n:  # the chunk goes in up to the next update time, then to the node after it
                    j = i + follower.to_next_node(checks.pending())
                    if a.until_sigma is None:  # (with --until-sigma every node is looked at)
                        k = int(np.searchsorted(chunk.time, session.next_update))
                        j = k if k > i else j
                    piece, i = _part(chunk, i, min(j, chunk.n)), min(j, chunk.n)
                    with intr.compute():
                        for ok, last in checks.feed(piece):  # (held back until its block has passed)
                            _push(follower, ok, session, f"{source} line {stream.line_of(last)}", name)
            with intr.compute():
                for ok, last in checks.feed(None, final=True):
                    _push(follower, ok, session, f"{source} line {stream.line_of(last)}", name)
            ended = True
        except _Stopped:
            return 0
        except _DataRefused as err:
            raise CLIError(str(err)) from None
        except (LogError, _EstimatorFault) as err:
            fault = err
        except KeyboardInterrupt:
            pass
        finally:
            stream.close()
        if not isinstance(fault, _EstimatorFault):
            try:
                with intr.compute():
                    if not ended:  # interrupted or a bad line: the samples held back for their check go in first
                        try:
                            for ok, last in checks.feed(None, final=True):
                                _push(follower, ok, session, f"{source} line {stream.line_of(last)}", name)
                        except (_EstimatorFault, _DataRefused):
                            pass  # (they fail their check: the estimate stays as it was)
                    follower.finish()  # the data up to here are valid: the short last bin goes in, as align does
                    session.answer(follower, float("inf"), final=True)
            except _Stopped:
                return 0
            except KeyboardInterrupt:
                pass
    if session.last is None:
        if fault is not None:
            raise CLIError(str(fault)) from None
        raise CLIError(f"{source}: the stream ended before the first complete bin; nothing estimated")
    session.close()
    if fault is not None:
        print(f"northbench: error: {' '.join(str(fault).split())}", file=sys.stderr, flush=True)
        return EXIT_USAGE
    if a.until_sigma is not None:
        why = "before the end of " + source if ended else "before the interrupt"
        print(f"northbench: the heading 1-sigma did not reach {a.until_sigma:g} deg {why}", file=sys.stderr, flush=True)
        return EXIT_NOT_REACHED
    return 0


def _push(follower, piece, session, where: str, name: str) -> None:
    """``piece`` into the follower, then the answer if one is due; an estimator failure names ``where``."""
    try:
        follower.push(piece)
        session.answer(follower, float(piece.time[-1]))
    except (_Stopped, KeyboardInterrupt):
        raise
    except Exception as err:  # the estimator failed on these data: keep what it knew
        raise _EstimatorFault(f"{where} (t={float(piece.time[-1]):.6g} s): {name} failed on the data so far "
                              f"({_one_line(err)}); the estimate before is kept") from None


class _EstimatorFault(Exception):
    """The estimator raised on the data pushed: the message names the input line and the data time."""


class _DataRefused(Exception):
    """The stream's data contradict what they claim (as align refuses a log): no estimate is valid."""


class _DataChecks:
    """What ``align`` checks on a whole log and a line-by-line reader cannot. The accelerometer magnitude:
    each ``BLOCK_S`` of data is held back until the median of its ``MAGNITUDE_WINDOW_S`` means is found
    within ``ACCEL_BAND``, so the estimator never sees a block that fails. With a stated bias bound, the
    gyros must show the Earth rate over the first ``EARTH_RATE_S`` (a refusal, as align's)."""

    BLOCK_S = 1.0
    EARTH_RATE_S = 120.0

    def __init__(self, a, first, sensor, source, stream):
        self.source, self.stream = source, stream
        self.accel_axes = np.asarray(first.accel_axes)
        self.dt = float(first.dt)
        self.earth = bool((a.grade or a.gyro_bias_sigma is not None) and all(first.gyro_axes))
        self.sensor = sensor
        self.t0 = float(first.time[0])
        self.held: list = []
        self.released = first.n  # samples given to the estimator (the warm-up's first)
        self.gyro_t: list | None = [first.time]
        self.gyro: list | None = [first.gyro]

    def earth_rate(self, t, g) -> None:
        """With a stated bias bound, refuse gyros that do not show the Earth rate on (t, g) (as align does)."""
        if not self.earth:
            return
        from northbench.scenarios import plausibility

        for f in plausibility.check_earth_rate(t, g, (True, True, True), self.sensor.gyro.bias_sigma, self.sensor.gyro.noise_density):
            raise _DataRefused(f"{self.source} (first {t[-1] - t[0]:.3g} s): {f.message}")

    def pending(self) -> int:
        """Samples held back, not yet given to the estimator."""
        return sum(p.n for p in self.held)

    def feed(self, piece, final: bool = False) -> list:
        """(piece, index of its last sample in the stream) of the pieces that passed, in order (``piece`` may
        be held back until its block is complete)."""
        if piece is not None:
            self.held.append(piece)
        n = sum(p.n for p in self.held)
        if not self.held or (n * self.dt < self.BLOCK_S and not final):
            return []
        out, self.held = self.held, []
        last = out[-1]
        if self.accel_axes.any():
            from northbench.scenarios.logio import ACCEL_BAND, MAGNITUDE_WINDOW_S, median_window_magnitude

            f = np.concatenate([np.where(self.accel_axes, p.accel, 0.0) for p in out])
            med = median_window_magnitude(f, max(1, min(f.shape[0], int(round(MAGNITUDE_WINDOW_S / self.dt)))))
            if not ACCEL_BAND[0] <= med <= ACCEL_BAND[1]:
                raise _EstimatorFault(
                    f"{self.source} line {self.stream.line_of(self.released + n - 1)} (t={float(last.time[-1]):.6g} s): accelerometer "
                    f"magnitude {med:.4g} m/s² over the last {n * self.dt:.3g} s, far from g ≈ 9.8 m/s² (expected median |f| within "
                    f"[{ACCEL_BAND[0]:g}, {ACCEL_BAND[1]:g}]); the estimate before is kept")
        if self.earth and self.gyro is not None:
            self.gyro_t += [p.time for p in out]
            self.gyro += [p.gyro for p in out]
            if final or float(last.time[-1]) - self.t0 >= self.EARTH_RATE_S:
                t, g = np.concatenate(self.gyro_t), np.concatenate(self.gyro)
                self.gyro_t = self.gyro = None  # checked once, on the first EARTH_RATE_S (or all there is)
                self.earth_rate(t, g)
        done = []
        for p in out:
            self.released += p.n
            done.append((p, self.released - 1))
        return done


def _part(chunk, i: int, j: int):
    from northbench.scenarios.record import ImuRecord

    if i == 0 and j == chunk.n:
        return chunk
    return ImuRecord(chunk.time[i:j], chunk.gyro[i:j], chunk.accel[i:j], chunk.gyro_axes, chunk.accel_axes, chunk.meta)
