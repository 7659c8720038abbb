"""The median of a sample, as ``np.median`` computes it, without numpy.ma.

``np.median`` imports numpy.ma on its first call (10–30 ms), on the path of every log read. This is its
algorithm by ``np.partition``: the middle value, or the mean of the two middle values; NaN where the
sample holds a NaN or is empty.
"""

from __future__ import annotations

import numpy as np


def median(x, axis: int | None = None, keepdims: bool = False):
    """The median of ``x`` over ``axis`` (None: all its values, a float), equal to ``np.median``."""
    a = np.asarray(x, dtype=float)
    if axis is None:
        a = a.ravel()
    else:
        a = np.moveaxis(a, axis, -1)
    n = a.shape[-1]
    if n == 0:
        out = np.full(a.shape[:-1], np.nan)
    else:
        h = n // 2
        kth = [h - 1, h, n - 1] if n % 2 == 0 else [h, n - 1]
        p = np.partition(a, kth, axis=-1)
        out = (p[..., h - 1] + p[..., h]) / 2.0 if n % 2 == 0 else p[..., h]
        out = np.where(np.isnan(p[..., -1]), np.nan, out)
    if axis is None:
        return float(out)
    return np.expand_dims(out, axis) if keepdims else out
