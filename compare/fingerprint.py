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
by provably unchanged code are kept). Modules are named without the ``northbench.`` prefix, in the
hash and in the imports it follows: the same code under another package name is the same code.
Imports are followed statically through the whole module (function-level imports included),
restricted to the packages named above; ``NEUTRAL`` modules are left out. A compiled (Cython) module
is fingerprinted by its ``.pyx`` source, installed beside it.
"""

from __future__ import annotations

import ast
import functools
import hashlib
import importlib.machinery
import importlib.util
import inspect
from pathlib import Path

KEY_HEX = 16
PREFIX = "northbench."  # the suite's import namespace
PROJECT_PACKAGES = ("scenarios", "estimators", "compare")  # named without PREFIX
SCENARIO_ROOTS = ("scenarios.generator", "scenarios.crlb")
ROW_ROOTS = ("compare.execute",)
# modules that cannot change a row's numbers: the allocator's thresholds, the run deadline (a run over
# it is recorded as an error either way), and the reading, checking and writing of IMU log files (a
# campaign's records come from the generator, never from a log)
NEUTRAL = frozenset({"compare.allocator", "estimators.deadline", "scenarios.logio", "scenarios.plausibility"})


def logical(modname: str) -> str:
    """A module's name without the suite's namespace prefix: 'northbench.scenarios.earth' → 'scenarios.earth'."""
    return modname[len(PREFIX) :] if modname.startswith(PREFIX) and modname[len(PREFIX) :].split(".")[0] in PROJECT_PACKAGES else modname


def real(modname: str) -> str:
    """The importable name of a module named by ``logical``."""
    return PREFIX + modname if modname.split(".")[0] in PROJECT_PACKAGES else modname


def _unprefix(tree: ast.AST) -> ast.AST:
    """Names of the suite's modules without PREFIX, in imports and in string references ('module:Class')."""
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and not node.level:
            node.module = logical(node.module)
        elif isinstance(node, ast.Import):
            for a in node.names:
                a.name = logical(a.name)
        elif isinstance(node, ast.Constant) and isinstance(node.value, str) and ":" in node.value and node.value.startswith(PREFIX):
            node.value = logical(node.value)  # an entry-point style reference 'northbench.estimators.lm:Class'
    return tree


def _strip_docstrings(tree: ast.AST) -> ast.AST:
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant) and isinstance(body[0].value.value, str):
                node.body = body[1:] or [ast.Pass()]
    return tree


@functools.lru_cache(maxsize=None)
def _parsed(modname: str) -> tuple[str, tuple[str, ...]] | None:
    """(AST hash, imported module names) of a module's source (``modname`` and the imports as
    ``logical`` names); None when it has no Python source."""
    try:
        spec = importlib.util.find_spec(real(modname))
    except (ImportError, ValueError):
        return None
    if spec is None or not spec.origin:
        return None
    if not spec.origin.endswith(".py"):
        return _compiled(spec.origin)
    with open(spec.origin, "rb") as f:
        src = f.read()
    tree = _normalised(src, spec.origin)
    imports: list[str] = []
    pkg = modname if spec.submodule_search_locations else modname.rpartition(".")[0]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            imports.extend(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            mod = import_from_module(node, pkg)
            imports.append(mod)
            imports.extend(f"{mod}.{a.name}" for a in node.names)  # `from pkg import submodule`
            imports.extend(_defining_modules(mod, [a.name for a in node.names]))
    return _tree_digest(tree), tuple(sorted(set(imports)))


def _compiled(origin: str) -> tuple[str, tuple[str, ...]] | None:
    """(hash, no imports) of a compiled extension module: of its Cython source beside it (installed with
    the package), else of the binary itself (safe, but machine-dependent); None for other files."""
    path = Path(origin)
    if not path.name.endswith(tuple(importlib.machinery.EXTENSION_SUFFIXES)):
        return None
    pyx = path.parent / (path.name.split(".", 1)[0] + ".pyx")
    if pyx.is_file():
        return pyx_digest(pyx.read_bytes()), ()
    return hashlib.sha256(path.read_bytes()).hexdigest(), ()


def pyx_digest(src: bytes) -> str:
    """A Cython module's fingerprint from its source: blank lines, comment lines (but not the
    ``# cython:`` directives, which change the code) and trailing blanks left out."""
    lines = []
    for line in src.decode("utf-8").splitlines():
        s = line.rstrip()
        if not s.strip() or (s.lstrip().startswith("#") and not s.lstrip().startswith("# cython:")):
            continue
        lines.append(s)
    return hashlib.sha256("\n".join(lines).encode()).hexdigest()


def import_from_module(node: ast.ImportFrom, pkg: str) -> str:
    """The module a ``from … import`` statement of a module in package ``pkg`` names (relative resolved)."""
    if node.level:
        parts = pkg.split(".")
        base = ".".join(parts[: len(parts) - node.level + 1])
        return f"{base}.{node.module}" if node.module else base
    return node.module or ""


def _normalised(src: bytes, filename: str) -> ast.AST:
    return _unprefix(ast.parse(src, filename=filename))


def _tree_digest(tree: ast.AST) -> str:
    return hashlib.sha256(ast.dump(_strip_docstrings(tree), include_attributes=False).encode()).hexdigest()


def source_digest(src: bytes, filename: str = "<source>") -> str:
    """A module's fingerprint from its source text: the AST hash of ``_parsed`` (docstrings, comments
    and layout left out)."""
    return _tree_digest(_normalised(src, filename))


def _defining_modules(mod: str, names) -> list[str]:
    """Where names imported from a package are defined (a package may export them lazily)."""
    if mod.split(".")[0] not in PROJECT_PACKAGES:
        return []
    try:
        pkg = importlib.import_module(real(mod))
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
            out.append(logical(m))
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
    mod = logical(inspect.getmodule(cls).__name__)
    top = mod.split(".")[0]
    return fingerprint((mod,), tuple(dict.fromkeys((top, "estimators", "scenarios"))))


def code_identity(cls: type) -> dict:
    """The three fingerprints of a run made by estimator class ``cls``."""
    return {"scenarios": scenarios_fingerprint(), "rows": rows_fingerprint(), "estimator": estimator_fingerprint(cls)}


def clear_cache() -> None:
    """Forget parsed sources (tests that edit code in place)."""
    for f in (_parsed, scenarios_fingerprint, rows_fingerprint, estimator_fingerprint):
        f.cache_clear()
