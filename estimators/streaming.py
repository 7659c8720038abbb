"""The streaming side of the estimator contract: samples pushed in chunks, an answer at any moment.

An online estimator (``online = True``) that can be streamed has a method
``follower(latitude, sensor, first) -> Follower`` (the built-in ones have theirs in
``estimators.followers``, outside the batch estimators' code). ``first`` is the opening window of the
stream (an ``ImuRecord``, FRD, rad/s, m/s², already checked as a log is); later samples arrive through
``Follower.push(chunk)``; ``Follower.snapshot()`` answers "heading, σ, initial heading, σ, gyro bias,
σ" at the last complete bin node; ``Follower.finish()`` ends the record (its short last bin goes in).
The answer equals the batch ``align`` on the same prefix of the record (the samples up to that node):
the filters run the very same steps, the smoother the same graph. A batch-only estimator has no
follower; ``make_follower`` refuses it with the reason.

``BinStream`` holds the samples of the bin being filled and hands out complete bins: the nodes are
every ``round(bin_s/dt)`` samples from the first, as ``geometry.node_indices`` lays them on a
whole record, so the bins of a stream are the bins of the record.
"""

from __future__ import annotations

import dataclasses
import time as _time
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from northbench.scenarios.record import ImuRecord

from .base import Estimator, UnsupportedInput, check_input
from .preintegration import Bins


@dataclass
class Snapshot:
    """What a follower knows at data time ``time`` (s, record clock); angles in rad, biases in rad/s."""

    time: float
    heading: float
    heading_sigma: float
    initial_heading: float
    initial_heading_sigma: float
    gyro_bias: np.ndarray
    gyro_bias_sigma: np.ndarray
    info: dict[str, Any] = field(default_factory=dict)

    def last(self) -> dict[str, Any]:
        """As ``Estimate.last()``."""
        return {
            "time": float(self.time),
            "heading": float(self.heading),
            "heading_sigma": float(self.heading_sigma),
            "initial_heading": float(self.initial_heading),
            "initial_heading_sigma": float(self.initial_heading_sigma),
            "gyro_bias": [float(x) for x in self.gyro_bias],
            "gyro_bias_sigma": [float(x) for x in self.gyro_bias_sigma],
        }


class BinStream:
    """Samples in, complete bins out (``take``), holding the samples of the bin being filled (and of the
    last bin handed out, for the short last bin a finished record ends with: ``take(final=True)``)."""

    def __init__(self, first: ImuRecord, bin_s: float):
        self.dt = float(first.dt)  # the sample period of the opening window fixes the bin layout
        self.m = max(1, int(round(bin_s * (1.0 / self.dt))))  # samples per bin (geometry.node_indices)
        self.gyro_axes, self.accel_axes = first.gyro_axes, first.accel_axes
        self.meta = dict(first.meta)
        self._t, self._g, self._a = [first.time], [first.gyro], [first.accel]
        self.n_held = first.n
        self.t_last = float(first.time[-1])
        self._prev = None  # the last bin handed out (its samples from its start node), for take(final=True)

    def push(self, chunk: ImuRecord) -> None:
        if chunk.n:
            self._t.append(chunk.time)
            self._g.append(chunk.gyro)
            self._a.append(chunk.accel)
            self.n_held += chunk.n
            self.t_last = float(chunk.time[-1])

    def to_next_node(self, pending: int = 0) -> int:
        """Samples still needed to complete the next bin, after ``pending`` more."""
        return self.m - (self.n_held + pending - 1) % self.m

    def _record(self, t, g, a) -> ImuRecord:
        rec = ImuRecord(t, g, a, self.gyro_axes, self.accel_axes, dict(self.meta))
        rec.__dict__["dt"] = self.dt  # (cached property) the stream's period, so a slice bins as the record does
        return rec

    def held(self) -> ImuRecord:
        """The samples held (from the last complete node on), as a record."""
        if len(self._t) > 1:
            self._t, self._g, self._a = [np.concatenate(self._t)], [np.concatenate(self._g)], [np.concatenate(self._a)]
        return self._record(self._t[0], self._g[0], self._a[0])

    def take(self, preintegrate: Callable[[ImuRecord], Bins], final: bool = False) -> Bins | None:
        """The complete bins held (None if there is none yet); keeps the samples from their last node on.
        ``final``: the record has ended — also the short last bin from the last node to the last sample,
        as a record's last bin is (``geometry.node_indices``)."""
        j = (self.n_held - 1) // self.m
        if j >= 1:
            rec = self.held()
            n = j * self.m + 1
            bins = preintegrate(self._record(rec.time[:n], rec.gyro[:n], rec.accel[:n]))
            k = n - 1
            self._prev = (rec.time[k - self.m : n].copy(), rec.gyro[k - self.m : n].copy(), rec.accel[k - self.m : n].copy())
            self._t, self._g, self._a = [rec.time[k:].copy()], [rec.gyro[k:].copy()], [rec.accel[k:].copy()]
            self.n_held -= k
            if not final or self.n_held < 2:
                return bins
            return _concat_bins(bins, self._last_bin(preintegrate))
        if final and self.n_held >= 2 and self._prev is not None:
            return self._last_bin(preintegrate)
        return None

    def _last_bin(self, preintegrate) -> Bins:
        """The short bin from the last node to the last sample: the last complete bin and it, preintegrated
        together as the end of a record (the short one alone may be shorter than a bin, which
        preintegration refuses), less the complete one."""
        rec = self.held()
        pt, pg, pa = self._prev
        both = preintegrate(self._record(np.concatenate([pt, rec.time[1:]]), np.concatenate([pg, rec.gyro[1:]]), np.concatenate([pa, rec.accel[1:]])))
        self._t, self._g, self._a = [rec.time[-1:].copy()], [rec.gyro[-1:].copy()], [rec.accel[-1:].copy()]
        self.n_held = 1
        return _bins_from(both, both.K - 1)


NODE_FIELDS = ("node_time", "node_index")  # Bins fields per node (K+1 entries)
RECORD_FIELDS = ("bias_hat", "gyro_axes")  # Bins fields of the whole record (not per bin)


def _bins_from(b: Bins, k: int) -> Bins:
    """Bins k… of ``b`` (node k becomes node 0)."""
    out = {}
    for f in dataclasses.fields(Bins):
        v = getattr(b, f.name)
        out[f.name] = v if f.name in RECORD_FIELDS or v is None else v[k:]
    out["node_index"] = out["node_index"] - out["node_index"][0]  # sample indices from the new node 0
    return Bins(**out)


def _concat_bins(a: Bins, b: Bins) -> Bins:
    """``a`` then ``b`` (b's node 0 is a's last node)."""
    out = {}
    for f in dataclasses.fields(Bins):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if f.name in RECORD_FIELDS or x is None:
            out[f.name] = x
        elif f.name in NODE_FIELDS:
            out[f.name] = np.concatenate([x, y[1:] + (x[-1] - y[0] if f.name == "node_index" else 0.0)])
        else:
            out[f.name] = np.concatenate([x, y])
    return Bins(**out)


class Follower:
    """A streamed estimator run. Subclasses implement ``_push(chunk)`` and ``_snapshot()``."""

    def __init__(self, estimator: Estimator):
        self.estimator = estimator
        self.wall = 0.0  # seconds spent inside push/snapshot

    def push(self, chunk: ImuRecord) -> None:
        t = _time.perf_counter()
        try:
            self._push(chunk)
        finally:
            self.wall += _time.perf_counter() - t

    def snapshot(self, cheap: bool = False) -> Snapshot | None:
        """The answer at the last complete bin node; None before the first one. ``cheap``: a follower may
        skip work that only guards the answer (a smoother's global check run recently) — for polling a
        threshold, confirmed by a full snapshot before it is acted on."""
        t = _time.perf_counter()
        try:
            return self._snapshot(cheap) if cheap else self._snapshot()
        finally:
            self.wall += _time.perf_counter() - t

    def finish(self) -> None:
        """The record has ended: take in the short last bin (from the last node to the last sample), as
        the batch run on the same record does. Nothing may be pushed after this."""
        t = _time.perf_counter()
        try:
            self._finish()
        finally:
            self.wall += _time.perf_counter() - t

    def _finish(self) -> None:  # a follower without a short last bin answers at its last complete node
        return None

    def nodes(self) -> int:
        """How many bin nodes the estimator has taken in (a new answer exists only when this grows)."""
        raise NotImplementedError

    def to_next_node(self, pending: int = 0) -> int:
        """Samples still needed before the next answer, after ``pending`` more (push at most this many to
        see every node); a follower without a ``BinStream`` in ``self.stream`` is fed sample by sample."""
        stream = getattr(self, "stream", None)
        return stream.to_next_node(pending) if isinstance(stream, BinStream) else 1

    def _push(self, chunk: ImuRecord) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def _snapshot(self) -> Snapshot | None:  # pragma: no cover - abstract
        raise NotImplementedError


# built-in estimator class → its follower class (module:name references, imported when used)
BUILTIN_FOLLOWERS = {
    "northbench.estimators.ekf:EKF": "northbench.estimators.followers:FilterFollower",
    "northbench.estimators.ukf:UKF": "northbench.estimators.followers:FilterFollower",
    "northbench.estimators.iekf:IEKF": "northbench.estimators.followers:FilterFollower",
    "northbench.estimators.isam2:ISAM2Smoother": "northbench.estimators.followers:ISAM2Follower",
}


def _follower_class(estimator: Estimator):
    """The follower factory of ``estimator``: its own ``follower`` method, else a built-in's; None if neither."""
    own = getattr(estimator, "follower", None)
    if callable(own):
        return own
    ref = BUILTIN_FOLLOWERS.get(f"{type(estimator).__module__}:{type(estimator).__qualname__}")
    if ref is None:
        return None
    import importlib

    mod, _, name = ref.partition(":")
    cls = getattr(importlib.import_module(mod), name)
    return lambda latitude, sensor, first: cls(estimator, latitude, sensor, first)


def streamable(estimator: Estimator) -> str | None:
    """None if ``estimator`` can be streamed, else the one-line reason it cannot."""
    if getattr(estimator, "online", False) and _follower_class(estimator) is not None:
        return None
    kind = "a batch estimator: it solves once on a finished record" if not getattr(estimator, "online", False) else "online but offers no follower"
    return f"{estimator.name!r} is {kind}; stream with an online estimator (isam2, ekf, ukf or iekf), or run align on the finished file"


def make_follower(estimator: Estimator, latitude: float, sensor, first: ImuRecord) -> Follower:
    """A follower of ``estimator`` on a stream opening with ``first``; the noise model is ``sensor``'s
    prior (the truth firewall of ``align``). Raises UnsupportedInput (one line) when it cannot be streamed."""
    why = streamable(estimator)
    if why:
        raise UnsupportedInput(why)
    check_input(estimator, first, latitude)
    return _follower_class(estimator)(float(latitude), sensor.prior(), first)
