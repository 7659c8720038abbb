"""One unit of work: generate a (grid point, seed)'s data once, run every estimator task on it, make rows.

The scenario is generated once and its Cramér–Rao bounds computed once: the unaided bound, and the
known-rotation bound (a platform known not to turn, or a turntable) when an estimator of the unit
assumes it (``Estimator.assumes``). Estimators get the sensor model's priors (``SensorModel.prior``:
never a realised bias) and never the truth. An exception inside an estimator is caught and recorded in
its rows (failed=True, error="Type: message"); it never stops the campaign. A run that exceeds its
deadline (``estimators.deadline``) is recorded the same way.

Each run is judged against the bound of what it was given and what it assumes (column
``bound_kind``): "unaided"; "aided" (the aid actually drawn added as a prior); "known-rotation"
(the estimator assumes a static platform).
"""

from __future__ import annotations

import numpy as np

from . import allocator
from .aiding import aid_draws
from .keys import canonical_json, scenario_hash64
from .metrics import judged_bounds_deg, judged_failure, run_metrics, wrap_deg

# The row builder's declared behaviour version (aiding, metrics, the rows' columns): part of every results
# row's key. Bump it with any change that moves a row's numbers or columns (the behaviour lock names it).
VERSION = "1"
MAX_ERROR_CHARS = 500
RAD_S_TO_DEG_H = 180.0 / np.pi * 3600.0


def execute_unit(unit) -> list[tuple[str, dict, list[str]]]:
    """Generate the unit's scenario once, run every task on it. → [(key, columns, grid_keys)]."""
    allocator.tune()
    from northbench.estimators import registry
    from northbench.estimators.deadline import run_deadline, expected_seconds
    from northbench.scenarios import ScenarioSpec, generate
    from northbench.scenarios.crlb import bound_model, heading_bound

    from .keys import run_seed

    times = np.asarray(unit.eval_times, dtype=float)
    m = times.size
    try:
        spec = ScenarioSpec.from_mapping(unit.spec, where="scenario")
        record, truth = generate(spec, run_seed(unit.root_seed, unit.spec, unit.seed_index))
    except Exception as e:
        msg = _err(e, "scenario: ")
        return [(t.key, _rows(unit, t, times, None, None, np.nan, msg), list(unit.point)) for t in unit.tasks]
    model = bound_model(truth)
    classes = {t.estimator.name: registry.load(t.estimator.name) for t in unit.tasks}
    need_known = any("static" in c.assumes for c in classes.values())
    bounds = {}
    for kind, rotation in (("gyro", "gyro"), ("known", "known")):
        if kind == "known" and not need_known:
            continue
        if model is None:
            bounds[kind] = (np.full(m, np.inf), np.full(m, np.inf))
            continue
        try:
            b = heading_bound(truth, model=model, eval_times=times, bin_s=unit.bound_bin_s, rotation=rotation)
            bounds[kind] = (np.degrees(b.initial), np.degrees(b.current))
        except Exception:
            bounds[kind] = (np.full(m, np.nan), np.full(m, np.nan))  # the bound stays NaN; the runs still count
    ctx = {
        "true_heading": truth.heading_at(times),
        "true_initial_heading": truth.heading0,
        "true_gyro_bias": truth.gyro_bias_at(times),
        "gyro_axes": tuple(truth.sensor.gyro.present),
        "bounds": bounds,
    }
    draws = aid_draws(unit.root_seed, scenario_hash64(unit.spec), unit.seed_index)
    noise_model = truth.sensor.prior()
    budget = expected_seconds(record.n, record.duration, _bin_of(unit))
    out = []
    for task in unit.tasks:
        cfg = task.estimator
        params = dict(cfg.given)
        aid = np.nan
        if cfg.aid is not None:
            aid = float(wrap_deg(np.degrees(truth.heading0) + cfg.aid.offset_deg(draws)))
            params["initial_heading_deg"] = aid
            params["initial_heading_sigma_deg"] = cfg.aid.sigma_deg
        try:
            est = registry.make(cfg.name, **params)
            with run_deadline(budget, f"{cfg.label} on {record.n} samples"):
                res = est.align(record, truth.latitude, noise_model, times)
            cols = _rows(unit, task, times, res, ctx, aid, "", classes[cfg.name])
        except Exception as e:
            cols = _rows(unit, task, times, None, ctx, aid, _err(e), classes.get(cfg.name))
        out.append((task.key, cols, list(unit.point)))
    return out


def _bin_of(unit) -> float:
    bins = [t.estimator.params.get("bin_s") for t in unit.tasks]
    bins = [b for b in bins if isinstance(b, (int, float)) and not isinstance(b, bool) and b > 0]
    return float(min(bins)) if bins else 1.0


def _err(e: BaseException, prefix: str = "") -> str:
    msg = " ".join(f"{type(e).__name__}: {e}".split())
    return (prefix + msg)[:MAX_ERROR_CHARS]


def _grid_value(v):
    if isinstance(v, (list, tuple, dict)):
        return canonical_json(v)
    return v


def judged_bounds(ctx, cfg, cls) -> tuple[np.ndarray, np.ndarray, np.ndarray, str]:
    """(unaided initial with the aid, judged initial, judged current, kind) bounds (deg) of one task."""
    static = cls is not None and "static" in cls.assumes and "known" in ctx["bounds"]
    g0, g1 = ctx["bounds"]["gyro"]
    k0, k1 = ctx["bounds"]["known"] if static else (np.nan, np.nan)
    kind = "known-rotation" if static else "unaided"
    if cfg.aid is not None:
        kind = "aided" if kind == "unaided" else kind + "+aided"
    draw = cfg.aid.draw_sigma_deg if cfg.aid is not None else np.nan
    aided0, j0, j1 = judged_bounds_deg(np.asarray(g0, dtype=float), np.asarray(g1, dtype=float), k0, k1, static, draw)
    return aided0, j0, j1, kind


def _rows(unit, task, times, res, ctx, aid, error: str, cls=None) -> dict:
    """The columns (compare.store schema) of one run: one row per evaluation time."""
    m = times.size
    nan = np.full(m, np.nan)
    cfg = task.estimator
    a = cfg.aid
    cols: dict = {
        "campaign": [unit.campaign] * m,
        "point": [unit.point_json] * m,
        "estimator": [cfg.label] * m,
        "seed_index": [unit.seed_index] * m,
        "t_s": times.tolist(),
        "key": [task.key] * m,
    }
    for g, v in unit.point.items():
        cols[g] = [_grid_value(v)] * m
    cols.update(
        {
            "run_id": [task.run_id] * m,
            "estimator_name": [cfg.name] * m,
            "estimator_version": [cfg.version] * m,
            "estimator_family": [cls.family if cls is not None else ""] * m,
            "params": [canonical_json(cfg.params)] * m,
            "code": [canonical_json(task.code)] * m,
            "initial_heading_error_deg": [a.error_deg if a is not None else np.nan] * m,
            "aid_distribution": [a.distribution if a is not None else ""] * m,
            "aid_sigma_deg": [a.sigma_deg if a is not None else np.nan] * m,
            "aid_draw_sigma_deg": [a.draw_sigma_deg if a is not None else np.nan] * m,
            "aid_heading_deg": [aid if aid is not None else np.nan] * m,
            "scenario": [canonical_json(unit.spec)] * m,
            "seed": [canonical_json(unit.seed_identity)] * m,
        }
    )
    deg = np.degrees
    if ctx is not None:
        aided0, j0, j1, kind = judged_bounds(ctx, cfg, cls)
        cols["heading_true_deg"] = deg(ctx["true_heading"])
        cols["initial_heading_true_deg"] = np.full(m, deg(ctx["true_initial_heading"]))
        cols["crlb_heading_deg"] = np.asarray(ctx["bounds"]["gyro"][1], dtype=float)
        cols["crlb_initial_heading_deg"] = np.asarray(ctx["bounds"]["gyro"][0], dtype=float)
        cols["crlb_initial_heading_aided_deg"] = aided0
        known = ctx["bounds"].get("known") if kind.startswith("known-rotation") else None  # a row is a function of its task alone
        cols["crlb_initial_heading_known_rotation_deg"] = np.asarray(known[0], dtype=float) if known else nan
        cols["bound_initial_deg"] = j0
        cols["bound_heading_deg"] = j1
        cols["bound_kind"] = [kind] * m
    else:
        for c in ("heading_true_deg", "initial_heading_true_deg", "crlb_heading_deg", "crlb_initial_heading_deg", "crlb_initial_heading_aided_deg", "crlb_initial_heading_known_rotation_deg", "bound_initial_deg", "bound_heading_deg"):
            cols[c] = nan
        cols["bound_kind"] = [""] * m
    if res is not None:
        mt = run_metrics(
            times,
            res.heading,
            res.heading_sigma,
            res.initial_heading,
            res.initial_heading_sigma,
            res.gyro_bias,
            res.wall_time,
            true_heading=ctx["true_heading"],
            true_initial_heading=ctx["true_initial_heading"],
            true_gyro_bias=ctx["true_gyro_bias"],
            gyro_axes=ctx["gyro_axes"],
            threshold_deg=unit.threshold_deg,
        )
        bs = np.asarray(res.gyro_bias_sigma, dtype=float).reshape(m, 3) * RAD_S_TO_DEG_H
        cols["heading_est_deg"] = deg(res.heading)
        cols["initial_heading_est_deg"] = deg(res.initial_heading)
        for c in ("heading_err_deg", "heading_sigma_deg", "initial_heading_err_deg", "initial_heading_sigma_deg", "nees", "nees_initial"):
            cols[c] = mt[c]
        for i, ax in enumerate("xyz"):
            cols[f"bias_err_deg_h_{ax}"] = mt[f"bias_err_deg_h_{ax}"]
            cols[f"bias_sigma_deg_h_{ax}"] = bs[:, i]
        cols["bias_remaining_pct"] = mt["bias_remaining_pct"]
        cols["converged"] = mt["converged"]
        cols["converged_initial"] = mt["converged_initial"]
        cols["failed"] = judged_failure(mt["initial_heading_err_deg"], cols["bound_initial_deg"], mt["heading_err_deg"], cols["bound_heading_deg"])
        cols["wall_time_s"] = mt["wall_time_s"]
        cols["real_time_factor"] = mt["real_time_factor"]
    else:
        for c in (
            "heading_est_deg",
            "initial_heading_est_deg",
            "heading_err_deg",
            "heading_sigma_deg",
            "initial_heading_err_deg",
            "initial_heading_sigma_deg",
            "nees",
            "nees_initial",
            "bias_err_deg_h_x",
            "bias_err_deg_h_y",
            "bias_err_deg_h_z",
            "bias_sigma_deg_h_x",
            "bias_sigma_deg_h_y",
            "bias_sigma_deg_h_z",
            "bias_remaining_pct",
            "wall_time_s",
            "real_time_factor",
        ):
            cols[c] = nan
        cols["converged"] = np.zeros(m, dtype=bool)
        cols["converged_initial"] = np.zeros(m, dtype=bool)
        cols["failed"] = np.ones(m, dtype=bool)
    cols["error"] = [error] * m
    return cols
