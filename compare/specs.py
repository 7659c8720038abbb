"""Where report and campaign specs are found: the user's ``./reports/*.toml`` first, then the built-in ones.

The built-in specs are the repository's ``reports/*.toml`` in a source checkout, and the package data
of ``northbench.specs`` in an installed wheel (the same files). A spec of the user's with the name of a
built-in one takes precedence; ``northbench list`` says which is which.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path

SOURCE_TREE = Path(__file__).resolve().parent.parent  # the repository, in a source checkout


def builtin_dir() -> Path | None:
    """The directory of the built-in specs (None if this installation has none)."""
    src = SOURCE_TREE / "reports"
    if (src / "summary.toml").is_file():
        return src
    import northbench

    d = Path(northbench.__file__).resolve().parent / "specs"  # the wheel's package data
    return d if d.is_dir() else None


def user_dir() -> Path:
    """The user's specs: ``reports/`` of the current directory."""
    return Path.cwd() / "reports"


@dataclass(frozen=True)
class Spec:
    name: str
    path: Path
    kind: str  # "report", "campaign" or "unknown"
    origin: str  # "yours" or "built-in"


def _kind(p: Path) -> str:
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return "unknown"
    return "report" if "report" in data else "campaign" if "campaign" in data or "estimator" in data else "unknown"


def _dirs() -> list[tuple[Path, str]]:
    out = [(user_dir(), "yours")]
    b = builtin_dir()
    if b is not None and b.resolve() != user_dir().resolve():
        out.append((b, "built-in"))
    elif b is not None:
        out[0] = (b, "built-in")  # run from the repository itself: its reports/ are the built-in ones
    return out


def find(name: str) -> Spec | None:
    """The spec called ``name`` (the user's before the built-in), or None."""
    for d, origin in _dirs():
        p = d / f"{name}.toml"
        if p.is_file():
            return Spec(name, p, _kind(p), origin)
    return None


def all_specs() -> dict[str, Spec]:
    """name → Spec for every spec found (a user's spec hides a built-in of the same name)."""
    out: dict[str, Spec] = {}
    for d, origin in _dirs():
        if not d.is_dir():
            continue
        for p in sorted(d.glob("*.toml")):
            out.setdefault(p.stem, Spec(p.stem, p, _kind(p), origin))
    return dict(sorted(out.items()))


def looked_in(name: str) -> str:
    """Where ``find`` looked, for an error message."""
    dirs = _dirs()
    here = f"reports/{name}.toml"
    return here + (" here and among the built-in specs" if len(dirs) > 1 else " among the built-in specs" if dirs[0][1] == "built-in" else " here")
