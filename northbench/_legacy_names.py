"""The import names before 0.2.0 (``scenarios``, ``estimators``, ``compare``), for one release.

A plug-in written as ``from estimators.base import Estimator`` keeps working when northbench loads it:
the old name is the very module ``northbench.estimators.base`` (so its classes are the suite's), with
one warning line that names the new import. A module or folder of the user's own called ``scenarios``
(anywhere on ``sys.path``) is found first and stays theirs; northbench itself never imports the old
names. Removed in 0.3.0.
"""

from __future__ import annotations

import importlib
import importlib.machinery
import importlib.util
import sys
import warnings

OLD = ("scenarios", "estimators", "compare")
PREFIX = "northbench."
_warned: set[str] = set()


class _Alias:
    """Loads an old name as the module of its new name (the same object). A loader and a finder are
    protocols: ``importlib.abc``, which would cost every command ~10 ms of imports, is not needed."""

    def __init__(self, target: str):
        self.target = target

    def create_module(self, spec):
        return importlib.import_module(self.target)

    def exec_module(self, module):
        pass


class LegacyNames:
    def find_spec(self, fullname, path=None, target=None):
        top = fullname.split(".")[0]
        if top not in OLD:
            return None
        if "." in fullname:
            if sys.modules.get(top) is not sys.modules.get(PREFIX + top):
                return None  # the user's own package of that name
        elif importlib.machinery.PathFinder.find_spec(fullname) is not None:
            return None  # a module or folder of the user's own comes first
        new = PREFIX + fullname
        try:
            if importlib.util.find_spec(new) is None:
                return None
        except (ImportError, ValueError):
            return None
        if top not in _warned:
            _warned.add(top)
            warnings.warn(f"northbench: {top!r} is imported as 'northbench.{top}' since 0.2.0; the old name goes in 0.3.0", FutureWarning, stacklevel=2)
        return importlib.machinery.ModuleSpec(fullname, _Alias(new))


def install() -> None:
    """Put the finder first on ``sys.meta_path`` (it declines every name but the three old ones)."""
    if not any(isinstance(f, LegacyNames) for f in sys.meta_path):
        sys.meta_path.insert(0, LegacyNames())
