"""The spatial graph's factors over a record that grows: ``GrowingFactors.extend(bins)`` as a stream
delivers bins (``isam2`` streamed, see estimators.followers).

The factors of bins already in a graph keep views of the arrays they were built from, so the per-bin
arrays (the bins and the levelling terms) live in buffers that double when full: appending bins costs
their own work. Once no full graph will be built again (a settled stream), ``forget_before(k)`` drops
what precedes node k: the buffers then hold a window that starts at a node ``base`` and are read
through ``Window`` (record node indices in, the window's rows out), so memory stays bounded over hours.
"""

from __future__ import annotations

from dataclasses import fields

import numpy as np

from northbench.scenarios.measurement import Levelling as LevellingModel

from .preintegration import Bins
from .spatial_graph import Levelling, SpatialFactors, ZerothGyro
from .streaming import NODE_FIELDS, RECORD_FIELDS

_BIN_FIELDS = tuple(f.name for f in fields(Bins) if f.name not in NODE_FIELDS + RECORD_FIELDS)
_LEVEL_FIELDS = ("P", "g", "u", "z", "PM", "PG", "sigma")  # scenarios.measurement.Levelling
TRIM_STEP = 256  # nodes dropped at a time by forget_before


class Window:
    """Rows base… of a per-node or per-bin array, indexed by record node: ``w[k]``, ``w[k0:k1]``, ``w[-1]``."""

    __slots__ = ("a", "base")

    def __init__(self, a: np.ndarray, base: int):
        self.a, self.base = a, int(base)

    def _at(self, k):
        if k is None:
            return None
        k = int(k)
        if k < 0:
            return self.a.shape[0] + k
        if k < self.base:
            raise IndexError(f"node {k} was dropped from the window (it starts at node {self.base})")
        return k - self.base

    def __getitem__(self, k):
        if isinstance(k, slice):
            return self.a[slice(self._at(k.start), self._at(k.stop), k.step)]
        return self.a[self._at(k)]

    @property
    def size(self) -> int:
        return self.base + self.a.shape[0]

    @property
    def shape(self) -> tuple:
        return (self.size,) + self.a.shape[1:]


class _Buffers:
    """Named arrays grown along their first axis, capacity doubled when full, the rows before a record
    index dropped by ``trim``; ``view(name)`` the filled part (a ``Window`` once trimmed)."""

    def __init__(self):
        self.arrays: dict[str, np.ndarray | None] = {}
        self.size: dict[str, int] = {}
        self.base: dict[str, int] = {}

    def append(self, name: str, a) -> None:
        if a is None:
            self.arrays[name], self.size[name], self.base[name] = None, 0, 0
            return
        a = np.asarray(a)
        buf, n = self.arrays.get(name), self.size.get(name, 0)
        self.base.setdefault(name, 0)
        if buf is None or n + a.shape[0] > buf.shape[0]:
            new = np.empty((max(2 * (n + a.shape[0]), 16),) + a.shape[1:], dtype=a.dtype)
            if buf is not None:
                new[:n] = buf[:n]
            self.arrays[name] = buf = new
        buf[n : n + a.shape[0]] = a
        self.size[name] = n + a.shape[0]

    def trim(self, name: str, base: int) -> None:
        """Drop the rows of ``name`` before record index ``base`` (a new array: views held elsewhere keep the old one)."""
        buf, cut = self.arrays[name], base - self.base[name]
        if buf is None or cut <= 0:
            return
        n = self.size[name] - cut
        new = np.empty((max(2 * n, 16),) + buf.shape[1:], dtype=buf.dtype)
        new[:n] = buf[cut : self.size[name]]
        self.arrays[name], self.size[name], self.base[name] = new, n, base

    def view(self, name: str):
        buf = self.arrays[name]
        if buf is None:
            return None
        v = buf[: self.size[name]]
        return v if self.base[name] == 0 else Window(v, self.base[name])


class GrowingFactors(SpatialFactors):
    """``SpatialFactors`` whose bins grow; node indices and the Earth-rate frame (t0) stay the record's."""

    def __init__(self, bins: Bins, latitude: float, sensor, compensation: str = "exact"):
        super().__init__(bins, latitude, sensor, compensation)
        self._latitude, self._sensor = latitude, sensor
        self._buf = _Buffers()
        self._forgotten = 0
        self._store(bins, self.levelling, first=True)

    def _store(self, bins: Bins, lev: Levelling, first: bool) -> None:
        buf = self._buf
        for name in NODE_FIELDS:
            a = getattr(bins, name)
            buf.append(name, a if first else a[1:])  # a segment's node 0 is the record's last node
        for name in _BIN_FIELDS:
            buf.append(name, getattr(bins, name))
        for name in _LEVEL_FIELDS:
            buf.append(name, getattr(lev.model, name))
        self._views()

    def _views(self) -> None:
        buf = self._buf
        self.bins = Bins(
            **{n: buf.view(n) for n in NODE_FIELDS + _BIN_FIELDS},
            bias_hat=self.bins.bias_hat,
            gyro_axes=self.bins.gyro_axes,
        )
        whole = Levelling.__new__(Levelling)  # the same terms, over the buffers (no recomputation)
        whole.model = LevellingModel(**{name: buf.view(name) for name in _LEVEL_FIELDS}, b_hat=self.levelling.model.b_hat)
        self.levelling = whole
        self.zeroth = ZerothGyro(self.bins, self.omega)

    def forget_before(self, k: int) -> None:
        """Drop what precedes node k: the gyro preintegrals (their factors, already built, hold their own
        copies) and, in steps of ``TRIM_STEP`` nodes, the per-bin rows. No full graph (``graph``,
        ``initial_values``, a rigid reduction) can be built after this; factors of bins from k on can."""
        for i in range(self._forgotten, min(k, len(self._pims))):
            self._pims[i] = None
        self._forgotten = max(self._forgotten, k)
        if k - self._buf.base["dt"] >= TRIM_STEP:
            for name in _BIN_FIELDS + _LEVEL_FIELDS:  # (the node times stay: 8 bytes a node, and t0 is needed)
                self._buf.trim(name, k)
            self._views()

    def extend(self, new: Bins) -> None:
        """Append ``new``, whose node 0 is the record's last node (sample indices relative to it)."""
        seg = SpatialFactors(new, self._latitude, self._sensor, self.compensation)
        self._pims.extend(seg._pims)
        lev = seg.levelling
        if self.compensation == "exact":  # the segment's up is referred to its own start; the record's to t0
            turn = self.frame_to_nav(self.bins.K).T  # Exp(ω_ie^n·(t_K − t0)), t_K the segment's start
            lev.model.u = lev.model.u @ turn.T
        offset = int(self.bins.node_index[-1])
        new = Bins(**{f.name: getattr(new, f.name) for f in fields(Bins)})
        new.node_index = new.node_index + offset
        self._store(new, lev, first=False)

