"""Start-up cost of the command line, whole process: `northbench --help`, `list estimators`, `align`.

    python benchmarks/startup.py [--against DIR [--against-python PY]] [--repeat 5] [--log LOG.csv]

Each command is timed as a fresh interpreter (``python -m northbench ...``, bytecode cached as in a
user's shell: ``benchmarks.user_env``), best of ``--repeat``. With
``--against DIR`` (another checkout, e.g. a worktree of an earlier commit) the two trees are timed
alternately and the ratio is printed, so the machine's load drifts out of the comparison. ``--log``
aligns that log with coarse (default: a 10-min 100-Hz static log simulated into a temporary folder).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from benchmarks import user_env  # noqa: E402


def _time(tree: Path, args: list[str], python: str = sys.executable) -> float:
    env = user_env(PYTHONPATH=str(tree))
    module = "northbench" if (tree / "northbench" / "__main__.py").is_file() else "compare.cli"  # trees before 0.2.0
    t0 = time.perf_counter()
    subprocess.run([python, "-m", module, *args], cwd=tree, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=False)
    return time.perf_counter() - t0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--against", type=Path)
    p.add_argument("--against-python", default=sys.executable, help="the interpreter of the other tree's environment (its own installed entry points)")
    p.add_argument("--repeat", type=int, default=5)
    p.add_argument("--log", type=Path)
    a = p.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        log = a.log
        if log is None:
            log = Path(tmp) / "static.csv"
            subprocess.run([sys.executable, "-m", "northbench", "simulate", "--motion", "static", "--grade", "navigation", "--duration", "600", "--seed", "1", "-o", str(log), "-q"], cwd=ROOT, check=True)
        cmds = {
            "--help": ["--help"],
            "list estimators": ["list", "estimators"],
            "align coarse": ["align", str(log), "--latitude", "40", "--estimator", "coarse"],
        }
        trees = [("this tree", ROOT)] + ([("against", a.against.resolve())] if a.against else [])
        print(f"{'command':<18}" + "".join(f"{name:>14}" for name, _ in trees) + ("       ratio" if a.against else ""))
        for label, args in cmds.items():
            best = {name: float("inf") for name, _ in trees}
            for _ in range(a.repeat):
                for name, tree in trees:  # alternately
                    best[name] = min(best[name], _time(tree, args, a.against_python if name == "against" else sys.executable))
            row = f"{label:<18}" + "".join(f"{best[n]:>12.3f} s" for n, _ in trees)
            if a.against:
                row += f"   {best['this tree'] / best['against']:>8.2f}x"
            print(row)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
