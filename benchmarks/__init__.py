"""Benchmarks of the suite (benchmarks/RESULTS.md holds what they measured, with the commands)."""

import os


def user_env(**extra: str) -> dict:
    """The environment of a timed child interpreter as a user's shell gives it: bytecode cached. A shell
    that sets PYTHONDONTWRITEBYTECODE (some CI images do) recompiles every module of the suite at every
    start; the first of the repetitions writes the cache, and the best of them is reported."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    env.update(extra)
    return env
