"""Levenberg–Marquardt over a gtsam factor graph, its loop in Python.

gtsam's ``LevenbergMarquardtOptimizer`` keeps its values in C++. Each call it makes to a Python
``CustomFactor`` (the levelling and zeroth-order factors of ``spatial_graph``) then receives a copy of
the whole ``Values``, because pybind11 copies a C++ reference it has not wrapped. That is O(nodes) per
factor call, so O(nodes²) per linearisation. ``optimize`` runs gtsam's algorithm: Marquardt's
diagonal damping, the λ schedule, the model-fidelity test and the convergence test of
``LevenbergMarquardtOptimizer`` with ``useFixedLambdaFactor``. gtsam still linearises, builds the
damped system and eliminates it (QR or Cholesky, as the params say). Only the loop runs in Python, so
the callbacks see the caller's own ``Values``. ``tests/test_levenberg.py`` holds it to gtsam's
optimiser on the same graphs; benchmarks/RESULTS.md has what it costs against that optimiser.
"""

from __future__ import annotations

import gtsam
import numpy as np

# constants of gtsam's LevenbergMarquardtParams that its Python binding does not expose
MIN_MODEL_FIDELITY = 1e-3
MIN_DIAGONAL = 1e-6
MAX_DIAGONAL = 1e32
_EPS = np.finfo(float).eps


def _converged(rel_tol: float, abs_tol: float, err_tol: float, current: float, new: float) -> bool:
    """gtsam's checkConvergence."""
    if new <= err_tol:
        return True
    decrease = current - new
    return decrease / current <= rel_tol or decrease <= abs_tol


def _sqrt_hessian_diagonal(linear: gtsam.GaussianFactorGraph, keys: list[int], dims: np.ndarray) -> np.ndarray:
    """√diag(AᵀA) of the whitened linear system, clamped as gtsam clamps it; columns in ``keys`` order."""
    S = linear.sparseJacobian_()  # 1-indexed (row, column, value) of [A | b]; columns: keys ascending
    n = int(dims.sum())
    col = S[1].astype(np.int64) - 1
    a = col < n
    d = np.bincount(col[a], weights=S[2][a] ** 2, minlength=n)
    return np.sqrt(np.clip(d, MIN_DIAGONAL, MAX_DIAGONAL))


def _diagonal_blocks(scale: np.ndarray, dims: np.ndarray, starts: np.ndarray) -> list[np.ndarray]:
    """diag(scale) cut into one square block per key (sizes ``dims``), the blocks of each size built as
    one (n, d, d) array."""
    blocks: list = [None] * len(dims)
    for d in set(dims.tolist()):
        at = np.flatnonzero(dims == d)
        i = np.arange(d)
        same = np.zeros((at.size, d, d))
        same[:, i, i] = scale[starts[at][:, None] + i]
        for j, block in zip(at.tolist(), same):
            blocks[j] = block
    return blocks


def optimize(graph: gtsam.NonlinearFactorGraph, values: gtsam.Values, params: gtsam.LevenbergMarquardtParams, prepare=None, gauss_newton_first: bool = False, keep_linear: bool = False):
    """Minimise ``graph`` from ``values``; returns (the solution, outer iterations), and with
    ``keep_linear`` the last linearisation too (a GaussianFactorGraph, None if none was made): at the
    solution, or at the point one converged step before it. ``prepare``, if given, is called with each
    Values before the graph evaluates it (``SpatialFactors.arm``).

    ``gauss_newton_first``: the steps are Gauss–Newton's (the undamped system, λ = 0) for as long as
    each passes the model-fidelity test; the first that does not (or an indeterminate system) starts
    the λ schedule at the params' first λ, and from there the algorithm is gtsam's. A Gauss–Newton step
    whose predicted decrease is below the relative tolerance ends the solve: it is taken, and the cost
    it would change by less than the tolerance is not evaluated. For a start already
    near the minimum: Marquardt's damping λ·diag(H) weighs on a direction by λ against that direction's
    curvature relative to diag(H), which for the heading (a rotation common to every node) is the
    smallest, so a fixed first λ slows exactly the direction the estimate is for."""
    prepare = prepare or (lambda v: None)
    ordering = gtsam.Ordering.ColamdNonlinearFactorGraph(graph)
    qr = params.getLinearSolverType() in ("MULTIFRONTAL_QR", "SEQUENTIAL_QR")
    diagonal = params.getDiagonalDamping()
    lam, factor = params.getlambdaInitial(), params.getlambdaFactor()
    lam_lo, lam_hi = params.getlambdaLowerBound(), params.getlambdaUpperBound()
    rel_tol, abs_tol, err_tol = params.getRelativeErrorTol(), params.getAbsoluteErrorTol(), params.getErrorTol()
    keys = sorted(values.keys())  # the column order of sparseJacobian_
    zero = values.zeroVectors()
    dims = np.array([zero.at(k).size for k in keys])
    starts = np.concatenate([[0], np.cumsum(dims)])
    zeros = {d: np.zeros(d) for d in set(dims.tolist())}

    damped_steps = not gauss_newton_first
    x = values
    prepare(x)
    error = graph.error(x)
    iterations = 0
    linear = None

    def done(x, iterations):
        return (x, iterations, linear) if keep_linear else (x, iterations)

    if error <= err_tol:
        return done(x, 0)
    while True:
        prepare(x)
        linear = graph.linearize(x)
        blocks = None
        previous = error
        while True:  # tryLambda until a step is taken or the search stops
            if damped_steps:
                if blocks is None:
                    scale = _sqrt_hessian_diagonal(linear, keys, dims) if diagonal else np.ones(starts[-1])
                    blocks = _diagonal_blocks(scale, dims, starts)
                damped = gtsam.GaussianFactorGraph()
                damped.push_back(linear)
                sigma = 1.0 / np.sqrt(lam)
                noise = {d: gtsam.noiseModel.Isotropic.Sigma(d, sigma) for d in set(dims.tolist())}
                add = damped.add  # GaussianFactorGraph.add(key, A, b, model): a JacobianFactor built in C++
                for key, block, dim in zip(keys, blocks, dims.tolist()):
                    add(key, block, zeros[dim], noise[dim])
            else:
                damped = linear
            try:
                tree = damped.eliminateMultifrontal(ordering, gtsam.EliminateQR) if qr else damped.eliminateMultifrontal(ordering)
                delta = tree.optimize()
                solved = True
            except RuntimeError:  # gtsam's IndeterminateLinearSystemException: raise λ and retry
                solved = False
            successful = stop = False
            if solved:
                old_lin = linear.error(gtsam.VectorValues.Zero(delta))
                lin_change = old_lin - linear.error(delta)
                if not damped_steps and 0 <= lin_change < rel_tol * error:
                    # a Gauss–Newton step that promises less than the convergence tolerance: the solve
                    # has converged; the step is taken without evaluating the cost it cannot change
                    iterations += 1
                    return done(x.retract(delta), iterations)
                if lin_change >= 0:
                    x_new = x.retract(delta)
                    prepare(x_new)
                    new_error = graph.error(x_new)
                    change = error - new_error
                    if lin_change > _EPS * old_lin:
                        fidelity = change / lin_change
                        successful = fidelity > MIN_MODEL_FIDELITY
                    else:
                        successful = True
                    if abs(change) < rel_tol * error:
                        stop = True
                elif not damped_steps and -lin_change < rel_tol * error:
                    stop = True  # at the minimum, the undamped system's change is rounding of either sign
            if successful:
                x, error = x_new, new_error
                if damped_steps:
                    lam = max(lam / factor, lam_lo)
                break
            if stop:
                break
            if not damped_steps:  # the Gauss–Newton step failed: gtsam's schedule from its first λ
                damped_steps = True
                continue
            lam *= factor
            if lam >= lam_hi:
                stop = True
                break
        iterations += 1
        if stop and not successful:
            return done(x, iterations)
        if iterations >= params.getMaxIterations() or _converged(rel_tol, abs_tol, err_tol, previous, error):
            return done(x, iterations)

