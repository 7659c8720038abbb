"""What a results row is keyed by, and what it records besides.

Identity (in the key): the run's scenario, grid point, seed, estimator configuration (name, declared
``version``, resolved hyper-parameters, aid), evaluation times and metric settings (compare.campaign),
and the declared behaviour versions of the three layers beneath the estimator: the scenario generator
(``scenarios.generator.VERSION``), the bound (``scenarios.crlb.VERSION``) and the row builder with its
metrics (``compare.execute.VERSION``). Editing code that does not change behaviour re-keys nothing; a
change that moves numbers bumps the version of the layer it moved, and the behaviour lock
(compare.lock) fails, naming the layer or estimator, when the numbers moved and the version did not.

Provenance (recorded in every row, never keyed): the source fingerprints of the code that made it
(compare.fingerprint), the suite version, the versions of the numerical libraries, and the digests of
the compiled kernels' sources that the running binaries were built from.
"""

from __future__ import annotations

import functools
import importlib
import json
import platform
from importlib import metadata

LIBRARIES = ("numpy", "scipy", "gtsam", "filterpy", "pandas", "pyarrow")
KERNELS = ("_preintegral_sums", "_chain_recursions")


def declared_versions() -> dict[str, str]:
    """The behaviour versions of the layers every row depends on, by layer."""
    from northbench.scenarios import crlb, generator

    from . import execute

    return {"generator": generator.VERSION, "bound": crlb.VERSION, "rows": execute.VERSION}


@functools.lru_cache(maxsize=None)
def libraries() -> str:
    """JSON of the Python and numerical library versions of this process."""
    out = {"python": platform.python_version()}
    for name in LIBRARIES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = ""
    return json.dumps(out, sort_keys=True, separators=(",", ":"))


@functools.lru_cache(maxsize=None)
def kernels() -> str:
    """JSON of the compiled kernels' source digests, as built into the running binaries."""
    out = {}
    for name in KERNELS:
        try:
            mod = importlib.import_module(f"northbench.estimators.{name}")
            out[name] = str(getattr(mod, "SOURCE_DIGEST", ""))[:16]
        except ImportError:
            out[name] = ""
    return json.dumps(out, sort_keys=True, separators=(",", ":"))
