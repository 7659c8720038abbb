"""Marginal covariances of a gtsam graph that stay finite-or-inf where gtsam.Marginals would throw.

The graph is linearised at the solution; its sparse whitened Jacobian J gives the information JᵀJ,
and the needed 3×3 blocks of its inverse come from one sparse LU solve (diagonally scaled). An
unobservable direction (singular information) yields inf, not an exception.
"""

from __future__ import annotations

import gtsam
import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu


def scaled_information(linear: gtsam.GaussianFactorGraph, n: int | None = None):
    """The information H = JᵀJ of a linearised graph's sparse whitened Jacobian J (gtsam's
    ``sparseJacobian_``: columns ordered by sorted key, the right-hand side last), diagonally scaled:
    (Hs, d), d = √diag(H) and Hs = D^-½·H·D^-½ (CSC), D = diag(H). Hs is None when some d is 0 (a
    direction no factor reaches). ``n``: the number of columns before the right-hand side (default:
    all but the last)."""
    S = linear.sparseJacobian_()
    rows, cols, vals = S[0].astype(int) - 1, S[1].astype(int) - 1, S[2]
    n = int(cols.max()) if n is None else n
    keep = cols < n
    J = sp.csc_matrix((vals[keep], (rows[keep], cols[keep])), shape=(int(rows.max()) + 1, n))
    H = (J.T @ J).tocsc()
    d = np.sqrt(H.diagonal())
    if np.any(d == 0):
        return None, d
    return (sp.diags(1.0 / d) @ H @ sp.diags(1.0 / d)).tocsc(), d


def marginal_covariances(graph: gtsam.NonlinearFactorGraph, values: gtsam.Values, keys, dim: int = 3, linear: gtsam.GaussianFactorGraph | None = None) -> dict:
    """{key: (dim, dim) covariance} for ``keys``; every variable of the graph must have dimension ``dim``.
    ``linear``: the graph already linearised (near ``values``), used instead of linearising it again."""
    gfg = graph.linearize(values) if linear is None else linear
    all_keys = sorted(gfg.keys())  # sparseJacobian_ orders columns by sorted key, the rhs last
    n = dim * len(all_keys)
    Hs, d = scaled_information(gfg, n)
    out = {}
    if Hs is None:
        return {k: np.full((dim, dim), np.inf) for k in keys}
    pos = {k: i for i, k in enumerate(all_keys)}
    E = np.zeros((n, dim * len(keys)))
    for j, k in enumerate(keys):
        E[dim * pos[k] : dim * pos[k] + dim, dim * j : dim * j + dim] = np.eye(dim)
    try:
        X = splu(Hs).solve(E / d[:, None]) / d[:, None]
    except RuntimeError:
        return {k: np.full((dim, dim), np.inf) for k in keys}
    for j, k in enumerate(keys):
        c = X[dim * pos[k] : dim * pos[k] + dim, dim * j : dim * j + dim]
        c = 0.5 * (c + c.T)
        out[k] = c if np.all(np.isfinite(c)) and np.all(np.diag(c) > 0) else np.full((dim, dim), np.inf)
    return out
