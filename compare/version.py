"""The suite's version: ``northbench.__version__``, its one source (pyproject.toml reads it too)."""

from __future__ import annotations


def suite_version() -> str:
    from northbench import __version__

    return __version__
