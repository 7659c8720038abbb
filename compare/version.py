"""The suite's version: the installed distribution's (pyproject.toml is its one source)."""

from __future__ import annotations


def suite_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("northbench")
    except PackageNotFoundError:
        return "unknown (not installed)"
