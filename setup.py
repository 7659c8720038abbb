"""The compiled kernels (Cython). Everything else about the package is in pyproject.toml.

Each kernel is built with the SHA-256 of its .pyx (the file's bytes) as the C macro NB_SOURCE_DIGEST,
which the module exposes as ``SOURCE_DIGEST``; ``estimators/kernels.py`` refuses a build whose digest
is not that of the .pyx beside it."""

import hashlib
from pathlib import Path

from Cython.Build import cythonize
from setuptools import Extension, setup

HERE = Path(__file__).resolve().parent


def kernel(name: str) -> Extension:
    pyx = f"estimators/{name}.pyx"
    digest = hashlib.sha256((HERE / pyx).read_bytes()).hexdigest()
    return Extension(f"northbench.estimators.{name}", [pyx], extra_compile_args=["-O3"], define_macros=[("NB_SOURCE_DIGEST", f'"{digest}"')])


setup(
    ext_modules=cythonize(
        [kernel("_preintegral_sums"), kernel("_chain_recursions")],
        compiler_directives={"language_level": 3},
    )
)
