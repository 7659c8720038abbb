"""The compiled (Cython) kernels, imported only when their build matches their source.

``load(name)`` imports ``northbench.estimators.<name>`` and compares the SHA-256 that setup.py baked
into the build (``SOURCE_DIGEST``) with the SHA-256 of ``<name>.pyx`` installed beside it. If they
differ (a .pyx edited but not rebuilt), or the build has no digest (it predates the check), it raises
``KernelMismatch`` instead of running the old binary. Without the .pyx (a wheel without sources) the
build is accepted. ``from .kernels import _chain_recursions`` goes through ``load`` too, and keeps the
kernel a static import, which is how the code fingerprint (``compare.fingerprint``) finds its source.
"""

from __future__ import annotations

import hashlib
import importlib
from pathlib import Path
from types import ModuleType

KERNELS = ("_preintegral_sums", "_chain_recursions")


class KernelMismatch(ImportError):
    """A compiled kernel that was not built from the .pyx beside it."""


def load(name: str, source_dir: str | Path | None = None) -> ModuleType:
    """The compiled module ``northbench.estimators.<name>``, checked against ``<name>.pyx`` in
    ``source_dir`` (by default the module's own directory)."""
    module = importlib.import_module(f"{__package__}.{name}")
    pyx = Path(source_dir if source_dir is not None else Path(module.__file__).parent) / f"{name}.pyx"
    if pyx.is_file() and getattr(module, "SOURCE_DIGEST", None) != hashlib.sha256(pyx.read_bytes()).hexdigest():
        raise KernelMismatch(
            f"the build of compiled kernel {module.__name__} does not match its source {pyx}: "
            "rebuild it with 'pip install -e .' from the checkout, or reinstall northbench",
            name=module.__name__,
            path=module.__file__,
        )
    return module


def __getattr__(name: str) -> ModuleType:
    if name in KERNELS:
        return load(name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
