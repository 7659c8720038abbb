"""Code fingerprints: which code made a result row.

A run's content key includes three fingerprints, so a row is never served by code that did not make
it:

- ``scenarios``: the scenario generator and the Cramér–Rao bound (``scenarios.generator``,
  ``scenarios.crlb`` and every project module they import);
- ``rows``: how a run becomes rows — aiding, metrics, the row builder (``compare.execute`` and what it
  imports, the estimator contract among it);
- ``estimator``: the estimator class's module and every module it imports from its own top-level
  package, ``estimators`` and ``scenarios`` (so a plug-in is fingerprinted like a built-in).

A module's fingerprint is the SHA-256 of its abstract syntax tree with docstrings removed: editing a
constant or a line of code changes it, editing a comment, a docstring or the layout does not (rows made
by provably unchanged code are kept). Imports are followed statically through the whole module
(function-level imports included), restricted to the packages named above; ``NEUTRAL`` modules are
left out.
"""

from __future__ import annotations

import ast
import functools
import hashlib
import importlib.util
import inspect

KEY_HEX = 16
PROJECT_PACKAGES = ("scenarios", "estimators", "compare")
SCENARIO_ROOTS = ("scenarios.generator", "scenarios.crlb")
ROW_ROOTS = ("compare.execute",)
# modules that cannot change a row's numbers: the allocator's thresholds, the run deadline (a run over
# it is recorded as an error either way), and the reading, checking and writing of IMU log files (a
# campaign's records come from the generator, never from a log)
NEUTRAL = frozenset({"compare.allocator", "estimators.deadline", "scenarios.logio", "scenarios.plausibility"})


def _strip_docstrings(tree: ast.AST) -> ast.AST:
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant) and isinstance(body[0].value.value, str):
                node.body = body[1:] or [ast.Pass()]
    return tree


@functools.lru_cache(maxsize=None)
def _parsed(modname: str) -> tuple[str, tuple[str, ...]] | None:
    """(AST hash, imported module names) of a module's source; None when it has no Python source."""
    try:
        spec = importlib.util.find_spec(modname)
    except (ImportError, ValueError):
        return None
    if spec is None or not spec.origin or not spec.origin.endswith(".py"):
        return None
    with open(spec.origin, "rb") as f:
        src = f.read()
    tree = ast.parse(src, filename=spec.origin)
    imports: list[str] = []
    pkg = modname if spec.submodule_search_locations else modname.rpartition(".")[0]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            imports.extend(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = pkg.split(".")
                base = ".".join(parts[: len(parts) - node.level + 1])
                mod = f"{base}.{node.module}" if node.module else base
            else:
                mod = node.module or ""
            imports.append(mod)
            imports.extend(f"{mod}.{a.name}" for a in node.names)  # `from pkg import submodule`
            imports.extend(_defining_modules(mod, [a.name for a in node.names]))
    digest = hashlib.sha256(ast.dump(_strip_docstrings(tree), include_attributes=False).encode()).hexdigest()
    return digest, tuple(sorted(set(imports)))


def _defining_modules(mod: str, names) -> list[str]:
    """Where names imported from a package are defined (a package may export them lazily)."""
    if mod.split(".")[0] not in PROJECT_PACKAGES:
        return []
    try:
        pkg = importlib.import_module(mod)
    except Exception:
        return []
    out = []
    for n in names:
        try:
            obj = getattr(pkg, n)
        except Exception:
            continue
        m = obj.__name__ if inspect.ismodule(obj) else getattr(obj, "__module__", None)
        if isinstance(m, str):
            out.append(m)
    return out


def closure(roots, packages=PROJECT_PACKAGES) -> list[str]:
    """The modules ``roots`` import, transitively, within the top-level ``packages`` (sorted)."""
    seen: set[str] = set()
    stack = list(roots)
    while stack:
        m = stack.pop()
        if m in seen or m in NEUTRAL or m.split(".")[0] not in packages:
            continue
        p = _parsed(m)
        if p is None:
            continue
        seen.add(m)
        stack.extend(p[1])
        parent = m.rpartition(".")[0]
        if parent:
            stack.append(parent)  # a package's __init__ runs on import
    return sorted(seen)


def fingerprint(roots, packages=PROJECT_PACKAGES) -> str:
    """A short hash of the code of ``roots`` and their closure."""
    h = hashlib.sha256()
    for m in closure(roots, packages):
        h.update(m.encode() + b"\0" + _parsed(m)[0].encode() + b"\n")
    return h.hexdigest()[:KEY_HEX]


@functools.lru_cache(maxsize=None)
def scenarios_fingerprint() -> str:
    return fingerprint(SCENARIO_ROOTS)


@functools.lru_cache(maxsize=None)
def rows_fingerprint() -> str:
    return fingerprint(ROW_ROOTS)


@functools.lru_cache(maxsize=None)
def estimator_fingerprint(cls: type) -> str:
    mod = inspect.getmodule(cls).__name__
    top = mod.split(".")[0]
    return fingerprint((mod,), tuple(dict.fromkeys((top, "estimators", "scenarios"))))


def code_identity(cls: type) -> dict:
    """The three fingerprints of a run made by estimator class ``cls``."""
    return {"scenarios": scenarios_fingerprint(), "rows": rows_fingerprint(), "estimator": estimator_fingerprint(cls)}


def clear_cache() -> None:
    """Forget parsed sources (tests that edit code in place)."""
    for f in (_parsed, scenarios_fingerprint, rows_fingerprint, estimator_fingerprint):
        f.cache_clear()
