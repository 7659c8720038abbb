"""Content keys: canonical JSON, its hash, and the seed of a run derived from its scenario."""

from __future__ import annotations

import hashlib
import json
import math

import numpy as np

KEY_HEX = 24


def canonical_json(obj) -> str:
    """Sorted keys, no spaces, no NaN: the form that is hashed."""
    return json.dumps(_jsonable(obj), sort_keys=True, separators=(",", ":"), allow_nan=False, ensure_ascii=True)


def _jsonable(v):
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (np.floating,)):
        return float(v)
    if isinstance(v, np.ndarray):
        return _jsonable(v.tolist())
    if isinstance(v, float) and not math.isfinite(v):
        return repr(v)  # "inf" / "nan" as strings: JSON has neither
    if v is None or isinstance(v, (bool, int, float, str)):
        return v
    return repr(v)


def content_hash(obj, n: int = KEY_HEX) -> str:
    return hashlib.sha256(canonical_json(obj).encode()).hexdigest()[:n]


def scenario_hash64(spec_dict: dict) -> int:
    return int(hashlib.sha256(canonical_json(spec_dict).encode()).hexdigest()[:16], 16)


def run_seed(root: int, spec_dict: dict, index: int) -> np.random.SeedSequence:
    return np.random.SeedSequence(root, spawn_key=(scenario_hash64(spec_dict), index))
