"""The command-line helper shared by the CLI tests: ``nb(*args)`` runs ``python -m northbench`` from this
checkout in a fresh process."""

import os
import subprocess
import sys

NB = [sys.executable, "-m", "northbench"]
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def nb(*args, cwd=None):
    env = dict(os.environ, PYTHONPATH=ROOT, MPLBACKEND="Agg")
    return subprocess.run(NB + list(args), capture_output=True, text=True, cwd=cwd, env=env, timeout=300)
