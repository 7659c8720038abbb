"""A compiled kernel runs only when its build matches the .pyx beside it (``estimators.kernels``)."""

import hashlib
import importlib
import os
import subprocess
import sys
from pathlib import Path

import pytest

from northbench.estimators import chain, kernels, preintegration
from northbench.estimators.kernels import KernelMismatch


def _pyx(name: str) -> Path:
    return Path(importlib.import_module(f"northbench.estimators.{name}").__file__).with_name(f"{name}.pyx")


@pytest.mark.parametrize("name", kernels.KERNELS)
def test_the_installed_kernel_was_built_from_the_pyx_beside_it(name):
    module = kernels.load(name)
    assert len(module.SOURCE_DIGEST) == 64  # baked in by setup.py, not the empty default
    assert module.SOURCE_DIGEST == hashlib.sha256(_pyx(name).read_bytes()).hexdigest()


def test_the_estimators_run_the_checked_kernels():
    assert chain._chain_recursions is kernels.load("_chain_recursions")
    assert preintegration.bin_sums is kernels.load("_preintegral_sums").bin_sums


@pytest.mark.parametrize("name", kernels.KERNELS)
def test_an_edited_source_refuses_the_build_in_one_line(name, tmp_path):
    src = _pyx(name).read_bytes()
    (tmp_path / f"{name}.pyx").write_bytes(src + b"\n# even an edit that only adds a comment\n")
    with pytest.raises(KernelMismatch) as e:
        kernels.load(name, source_dir=tmp_path)
    msg = str(e.value)
    assert "\n" not in msg and f"northbench.estimators.{name}" in msg and "does not match its source" in msg and "pip install -e ." in msg
    assert isinstance(e.value, ImportError)
    (tmp_path / f"{name}.pyx").write_bytes(src)  # the same bytes elsewhere: accepted
    assert kernels.load(name, source_dir=tmp_path) is kernels.load(name)


def test_a_build_without_a_digest_is_refused_and_one_without_sources_accepted(tmp_path, monkeypatch):
    module = kernels.load("_chain_recursions")
    assert kernels.load("_chain_recursions", source_dir=tmp_path) is module  # no .pyx there: a wheel without sources
    monkeypatch.delattr(module, "SOURCE_DIGEST")  # a build from before the check
    with pytest.raises(KernelMismatch, match="_chain_recursions does not match its source"):
        kernels.load("_chain_recursions")


def test_importing_an_estimator_over_a_mismatched_kernel_fails(tmp_path):
    """What a user sees: the import of the module that uses the kernel raises, nothing runs."""
    (tmp_path / "_chain_recursions.pyx").write_bytes(_pyx("_chain_recursions").read_bytes() + b"\n# edited\n")
    code = (
        "import sys, northbench.estimators.kernels as k\n"
        "real = k.load\n"
        f"k.load = lambda name, source_dir=None: real(name, source_dir={str(tmp_path)!r})\n"
        "try:\n    import northbench.estimators.chain\n"
        "except k.KernelMismatch as e:\n    print(e); sys.exit(3)\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    r = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 3, r.stdout + r.stderr
    assert "_chain_recursions does not match its source" in r.stdout and r.stdout.count("\n") == 1
