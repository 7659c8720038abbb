"""northbench: gyrocompassing estimators compared on the same scenarios, against the Cramér–Rao bound.

The suite's packages live under this one name — ``northbench.scenarios`` (scenario generator, sensor
models, the bound), ``northbench.estimators`` (the estimator contract, the built-ins, the conformance
kit) and ``northbench.compare`` (campaigns, results store, reports, the command line) — so that no
generic top-level name (``scenarios``, ``compare``) is installed or shadowed by a user's own folder.

In the repository the three are the top-level folders ``scenarios/``, ``estimators/`` and ``compare/``
(the wheel maps them under ``northbench/``); run from a source checkout, this package's path reaches
them there.
"""

from __future__ import annotations

import os as _os

__version__ = "0.2.0"

_here = _os.path.dirname(_os.path.abspath(__file__))
_root = _os.path.dirname(_here)
if not _os.path.isdir(_os.path.join(_here, "scenarios")) and _os.path.isfile(_os.path.join(_root, "scenarios", "generator.py")):
    __path__.append(_root)  # a source checkout: northbench.scenarios is ROOT/scenarios

from . import _legacy_names  # noqa: E402  (the pre-0.2 import names, with a warning, for one release)

_legacy_names.install()
