"""The compiled kernels (Cython). Everything else about the package is in pyproject.toml."""

from Cython.Build import cythonize
from setuptools import Extension, setup

setup(
    ext_modules=cythonize(
        [
            Extension("northbench.estimators._preintegral_sums", ["estimators/_preintegral_sums.pyx"], extra_compile_args=["-O3"]),
            Extension("northbench.estimators._chain_recursions", ["estimators/_chain_recursions.pyx"], extra_compile_args=["-O3"]),
        ],
        compiler_directives={"language_level": 3},
    )
)
