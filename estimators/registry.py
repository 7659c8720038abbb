"""Estimator registry: built-ins and plug-ins found through the entry-point group ``northbench.estimators``.

Entries are string references ("module:Class"), loaded lazily: only the selected estimator is imported
(gymnasium-style). The built-in table below makes the suite work from a source checkout too. Its names
are reserved: loading one reads no entry point, and an entry point that gives one of them another
class is ignored and reported by ``conflicts`` (``northbench list estimators`` shows it), so a plug-in
cannot silently take the place of a built-in that reports compare against. The entry points are read
once per process (per ``sys.path``).
"""

from __future__ import annotations

import functools
import importlib
import importlib.util
import sys

from .base import Estimator

GROUP = "northbench.estimators"

BUILTINS: dict[str, str] = {
    "coarse": "northbench.estimators.coarse:Coarse",
    "lm": "northbench.estimators.lm:LevenbergMarquardt",
    "isam2": "northbench.estimators.isam2:ISAM2Smoother",
    "ekf": "northbench.estimators.ekf:EKF",
    "ukf": "northbench.estimators.ukf:UKF",
    "ekf-rts": "northbench.estimators.ekf:EKFRTS",
    "iekf": "northbench.estimators.iekf:IEKF",
}

DEFAULT = "isam2"  # the best smoother: online, and efficient at the bound


class UnknownEstimator(KeyError):
    def __str__(self) -> str:
        return str(self.args[0])


def references() -> dict[str, str]:
    """name → 'module:Class' for every known estimator (nothing imported)."""
    refs = dict(_builtins(tuple(sys.path)))  # a copy: the cached dict stays the built-ins alone
    for name, value in _entry_points(tuple(sys.path)):
        refs.setdefault(name, value)
    return dict(sorted(refs.items()))


def conflicts() -> dict[str, str]:
    """name → 'module:Class' of the entry points ignored because they give a built-in's name another class."""
    builtins = _builtins(tuple(sys.path))
    return {n: v for n, v in _entry_points(tuple(sys.path)) if n in builtins and v != builtins[n]}


@functools.lru_cache(maxsize=8)
def _builtins(path: tuple[str, ...]) -> dict[str, str]:
    return {k: v for k, v in BUILTINS.items() if _module_exists(v)}


@functools.lru_cache(maxsize=8)
def _entry_points(path: tuple[str, ...]) -> tuple[tuple[str, str], ...]:
    """(name, value) of the group's entry points on ``path`` (the cache key: sys.path when read)."""
    from importlib.metadata import entry_points  # ~35 ms to import: only when a name is not a built-in

    return tuple((ep.name, ep.value) for ep in entry_points(group=GROUP))


def _reference(name: str) -> str:
    """'module:Class' of ``name``: a built-in without reading entry points, else from them."""
    ref = _builtins(tuple(sys.path)).get(name)
    if ref is not None:
        return ref
    refs = references()
    if name not in refs:
        raise UnknownEstimator(f"unknown estimator {name!r}: expected one of {', '.join(refs)}")
    return refs[name]


def _module_exists(ref: str) -> bool:
    mod = ref.split(":")[0]
    try:
        return importlib.util.find_spec(mod) is not None
    except (ImportError, ValueError):
        return False


def names() -> list[str]:
    return list(references())


def load(name: str) -> type[Estimator]:
    """The estimator class registered under ``name`` (imports only that one)."""
    ref = _reference(name)
    mod, _, attr = ref.partition(":")
    cls = getattr(importlib.import_module(mod), attr)
    if not (isinstance(cls, type) and issubclass(cls, Estimator)):
        raise UnknownEstimator(f"{ref} is not an Estimator subclass")
    return cls


def make(name: str, **params) -> Estimator:
    """An instance of estimator ``name`` with hyper-parameters ``params``."""
    cls = load(name)
    try:
        return cls(**params)
    except TypeError as e:
        raise ValueError(f"estimator {name!r}: bad hyper-parameters {params}: {e}") from None


_DESCRIBED = ("version", "models", "summary", "family")


def describe(name: str) -> dict:
    """version, models, summary and family of estimator ``name``, read from its source without
    importing it (the class attributes written as literals, followed through base classes); the class
    is imported only where the source does not tell."""
    mod, _, attr = _reference(name).partition(":")
    found = _literal_attributes(mod, attr, depth=0)
    if found is None or any(k not in found for k in _DESCRIBED):
        cls = load(name)
        found = {k: getattr(cls, k) for k in _DESCRIBED}
    return {k: found[k] for k in _DESCRIBED}


def _literal_attributes(mod: str, cls_name: str, depth: int) -> dict | None:
    """Literal class attributes of ``mod.cls_name`` and its bases (nearest first), or None."""
    import ast

    if depth > 8:
        return None
    try:
        spec = importlib.util.find_spec(mod)
        src = open(spec.origin, encoding="utf-8").read() if spec and spec.origin and spec.origin.endswith(".py") else None
    except (ImportError, ValueError, OSError):
        return None
    if src is None:
        return None
    tree = ast.parse(src)
    names = {}  # name imported into the module → (module, name)
    pkg = mod.rpartition(".")[0] if not (spec.submodule_search_locations) else mod
    for node in tree.body:
        if isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = pkg.split(".")
                base = ".".join(parts[: len(parts) - node.level + 1] + ([node.module] if node.module else []))
            for a in node.names:
                names[a.asname or a.name] = (base, a.name)
    classes = {n.name: n for n in tree.body if isinstance(n, ast.ClassDef)}
    node = classes.get(cls_name)
    if node is None:
        return None
    out: dict = {}
    for st in node.body:
        targets = st.targets if isinstance(st, ast.Assign) else [st.target] if isinstance(st, ast.AnnAssign) and st.value is not None else []
        for t in targets:
            if isinstance(t, ast.Name) and t.id in _DESCRIBED:
                try:
                    out[t.id] = ast.literal_eval(st.value)
                except ValueError:
                    pass
    for b in node.bases:
        if not isinstance(b, ast.Name):
            continue
        if b.id in classes:
            inherited = _literal_attributes(mod, b.id, depth + 1)
        elif b.id in names:
            inherited = _literal_attributes(names[b.id][0], names[b.id][1], depth + 1)
        else:
            inherited = None
        for k, v in (inherited or {}).items():
            out.setdefault(k, v)
    return out
