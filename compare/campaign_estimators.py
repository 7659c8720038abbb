"""One ``[[estimator]]`` entry of a campaign, checked and resolved into an ``EstimatorConfig``.

The estimator's name is checked by the registry, its hyper-parameter names by the class's
``_param_names()``, their values against the constraints the class declares and their types against
the class defaults; the entry's aid (compare.aiding) against what the class takes. Finally the class is
constructed once, so its own checks run before any work starts. Also here: ``CampaignError`` and the
value checks every table of a campaign shares (compare.campaign re-exports them).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field

from .aiding import DISTRIBUTIONS, Aid
from .keys import canonical_json

AIDING_PARAMS = ("initial_heading_deg", "initial_heading_sigma_deg")


class CampaignError(ValueError):
    """An invalid campaign; the message names the file and key path. One line."""


# ---------------------------------------------------------------------------------------------------
def _num(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _fmt(v) -> str:
    return repr(v)


_ESTIMATOR_KEYS = ("name", "label", "params", "initial_heading_error_deg", "aid_distribution", "aid_sigma_deg")


@dataclass(frozen=True)
class EstimatorConfig:
    label: str
    name: str
    version: str
    params: dict  # resolved: every hyper-parameter with its value (defaults filled in)
    given: dict  # the hyper-parameters as written (passed to the constructor)
    aid: Aid | None = None  # the initial heading handed to an estimator that takes one
    code: dict = field(default_factory=dict)  # compare.fingerprint.code_identity of the class

    @property
    def initial_heading_error_deg(self) -> float | None:
        return self.aid.error_deg if self.aid is not None else None

    def identity(self) -> dict:
        return {
            "label": self.label,
            "name": self.name,
            "version": self.version,
            "params": self.params,
            "aid": self.aid.identity() if self.aid is not None else None,
        }


def _estimator_config(e, path: str, where: str) -> EstimatorConfig:
    from northbench.estimators import registry

    if not isinstance(e, dict):
        raise CampaignError(f"{where}: {path}: expected a table with a name, got {_fmt(e)}")
    for k in e:
        if k not in _ESTIMATOR_KEYS:
            raise CampaignError(f"{where}: {path}.{k}: unknown key (known: {', '.join(_ESTIMATOR_KEYS)})")
    name = e.get("name")
    if not isinstance(name, str) or not name:
        raise CampaignError(f"{where}: {path}.name: expected an estimator name, got {_fmt(name)}")
    try:
        cls = registry.load(name)
    except registry.UnknownEstimator as err:
        raise CampaignError(f"{where}: {path}.name: {err}") from None
    except Exception as err:  # a broken plug-in
        raise CampaignError(f"{where}: {path}.name: estimator {name!r} cannot be loaded ({type(err).__name__}: {err})") from None
    label = e.get("label", name)
    if not isinstance(label, str) or not label or any(ch in label for ch in "\n\r\t"):
        raise CampaignError(f"{where}: {path}.label: expected a non-empty one-line string, got {_fmt(label)}")
    params = e.get("params", {})
    if not isinstance(params, dict):
        raise CampaignError(f"{where}: {path}.params: expected a table of hyper-parameters, got {_fmt(params)}")
    names = cls._param_names()
    defaults = _defaults(cls)
    given = {}
    for k, v in params.items():
        pp = f"{path}.params.{k}"
        if k not in names:
            raise CampaignError(f"{where}: {pp}: unknown hyper-parameter of {name!r} (known: {', '.join(names) or 'none'})")
        d = defaults.get(k)
        bad_param = cls.check_params({k: v})
        if bad_param:
            raise CampaignError(f"{where}: {path}.params.{bad_param}")
        if d is not None:
            what = _type_mismatch(v, d)
            if what:
                raise CampaignError(f"{where}: {pp}: expected {what}, got {_fmt(v)}")
        if isinstance(d, float) and _int(v):
            v = float(v)  # 1 and 1.0 are one configuration
        if isinstance(v, float) and not math.isfinite(v):
            raise CampaignError(f"{where}: {pp}: expected a finite number, got {_fmt(v)}")
        given[k] = v
    aid = _aid_config(e, path, where, name, cls, given)
    try:
        trial = dict(given)
        if aid is not None:
            trial.update({"initial_heading_deg": 0.0, "initial_heading_sigma_deg": aid.sigma_deg})
        inst = cls(**trial)
        resolved = inst.get_params()
    except Exception as err:
        raise CampaignError(f"{where}: {path}.params: estimator {name!r} refuses these hyper-parameters ({' '.join(str(err).split())})") from None
    if aid is not None:
        for p in AIDING_PARAMS:
            resolved[p] = "aided"  # per-run value, derived from the truth and the aid
    resolved = json.loads(canonical_json(resolved))
    from .fingerprint import code_identity

    return EstimatorConfig(label=label, name=name, version=str(cls.version), params=resolved, given=given, aid=aid, code=code_identity(cls))


def _aid_config(e: dict, path: str, where: str, name: str, cls, given: dict) -> Aid | None:
    """The aid of an [[estimator]] table (initial_heading_error_deg, aid_distribution, aid_sigma_deg)."""
    err = e.get("initial_heading_error_deg")
    if err is None:
        for k in ("aid_distribution", "aid_sigma_deg"):
            if k in e:
                raise CampaignError(f"{where}: {path}.{k}: needs initial_heading_error_deg (the scale of the aid)")
        return None
    if not (_num(err) and 0 < err <= 180):
        raise CampaignError(f"{where}: {path}.initial_heading_error_deg: expected a number in (0, 180] degrees, got {_fmt(err)}")
    if not cls.takes_aid:
        raise CampaignError(f"{where}: {path}.initial_heading_error_deg: estimator {name!r} takes no initial heading (its class does not declare takes_aid)")
    clash = [p for p in AIDING_PARAMS if p in given]
    if clash:
        raise CampaignError(f"{where}: {path}.params.{clash[0]}: set by the runner from initial_heading_error_deg; give one or the other")
    dist = e.get("aid_distribution", "normal")
    if dist not in DISTRIBUTIONS:
        raise CampaignError(f"{where}: {path}.aid_distribution: expected one of {', '.join(DISTRIBUTIONS)}, got {_fmt(dist)}")
    sig = e.get("aid_sigma_deg")
    if sig is not None and not (_num(sig) and 0 < sig <= 180):
        raise CampaignError(f"{where}: {path}.aid_sigma_deg: expected a declared sigma in (0, 180] degrees, got {_fmt(sig)}")
    return Aid(error_deg=float(err), distribution=dist, declared_sigma_deg=None if sig is None else float(sig))


def _defaults(cls) -> dict:
    import inspect

    sig = inspect.signature(cls.__init__)
    return {p.name: p.default for p in sig.parameters.values() if p.kind == p.KEYWORD_ONLY and p.default is not inspect.Parameter.empty}


def _type_mismatch(v, default) -> str | None:
    """A description of the expected type if ``v`` does not match the default's type."""
    if isinstance(default, bool):
        return None if isinstance(v, bool) else "true or false"
    if isinstance(default, int):
        return None if _int(v) else "an integer"
    if isinstance(default, float):
        return None if _num(v) else "a number"
    if isinstance(default, str):
        return None if isinstance(v, str) else "a string"
    return None
