"""The truth sidecar written beside a simulated log: LOG.truth.json."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from northbench.scenarios.atomic import atomic_write_text
from northbench.scenarios.crlb import bound_model, heading_bound  # noqa: F401 (bound_model re-exported)
from northbench.scenarios.record import Truth


def truth_path(log_path) -> Path:
    p = Path(log_path)
    return p.with_name(p.stem + ".truth.json") if p.suffix else p.with_name(p.name + ".truth.json")


def truth_document(truth: Truth, seed) -> dict:
    """JSON-ready truth: attitude summary, sensor errors applied, and the Cramér–Rao bounds."""
    model = bound_model(truth)
    crlb0 = crlb1 = None
    if model is not None:
        b = heading_bound(truth, model=model)
        crlb0, crlb1 = float(np.degrees(b.initial[-1])), float(np.degrees(b.current[-1]))
    s = truth.sensor
    return {
        "latitude_deg": float(np.degrees(truth.latitude)),
        "heading0_deg": float(np.degrees(truth.heading0)),
        "heading_end_deg": float(np.degrees(truth.heading_end)),
        "duration_s": float(truth.time[-1] - truth.time[0]),
        "gyro_bias_rad_s": [float(x) for x in truth.gyro_bias],
        "gyro_arw_rad_rt_s": [float(x) for x in s.gyro.noise_density],
        "gyro_bias_end_rad_s": [float(x) for x in truth.gyro_bias_t[-1]],
        "accel_bias_m_s2": [float(x) for x in truth.accel_bias],
        "gyro_scale": [float(x) for x in truth.gyro_scale],
        # JSON has no infinity: an unobservable heading is reported as null
        "crlb_heading_deg": crlb0 if crlb0 is not None and np.isfinite(crlb0) else None,
        "crlb_heading_end_deg": crlb1 if crlb1 is not None and np.isfinite(crlb1) else None,
        "crlb_model": model,
        "seed": seed,
        "sensor": s.to_dict(),
        "spec": truth.spec,
    }


def write_truth(log_path, doc: dict, path=None) -> Path:
    """Write ``doc`` to ``path``, by default beside the log (``truth_path(log_path)``)."""
    p = Path(path) if path is not None else truth_path(log_path)
    atomic_write_text(p, json.dumps(doc, indent=2) + "\n")
    return p
