"""`northbench align` (isam2) against a hand-written gtsam script on the same log, whole process each.

    python benchmarks/align_speed.py [--repeat 5] [--log LOG.csv] [--against DIR]

The log (default: a 10-min, 100-Hz tactical 6°/s carousel, heading 30°, simulated into a temporary
folder) is aligned by ``northbench align LOG --latitude 40 --grade tactical`` and by
``benchmarks/handwritten_gtsam.py`` (per-sample AHRS preintegration, batch LM, four starts), timed
alternately as fresh interpreters (bytecode cached, as in a user's shell: ``benchmarks.user_env``),
best of ``--repeat``; both answers are printed beside the times. ``--against DIR`` times another
checkout's align (PYTHONPATH=DIR) in the same rotation.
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


def _run(cmd: list[str], tree: Path | None = None) -> tuple[float, str]:
    env = user_env() if tree is None else user_env(PYTHONPATH=str(tree))
    t0 = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True, check=True, env=env, cwd=tree)
    return time.perf_counter() - t0, r.stdout


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeat", type=int, default=5)
    p.add_argument("--log", type=Path)
    p.add_argument("--against", type=Path, help="another checkout (e.g. a worktree of an earlier commit): its align timed alternately too")
    a = p.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        log = a.log
        if log is None:
            log = Path(tmp) / "carousel.csv"
            subprocess.run([sys.executable, "-m", "northbench", "simulate", "--motion", "carousel", "--yaw-rate", "6", "--grade", "tactical", "--latitude", "40",
                            "--heading", "30", "--duration", "600", "--rate-hz", "100", "--seed", "3", "-o", str(log), "-q"], check=True)
        cmds = {
            "northbench align (isam2)": [sys.executable, "-m", "northbench", "align", str(log), "--latitude", "40", "--grade", "tactical"],
            "hand-written gtsam script": [sys.executable, str(ROOT / "benchmarks" / "handwritten_gtsam.py"), str(log), "--latitude", "40", "--arw", "0.01", "--vrw", "0.03"],
        }
        trees = {}
        if a.against:
            cmds["northbench align (against)"] = cmds["northbench align (isam2)"]
            trees["northbench align (against)"] = a.against.resolve()
        best = {k: float("inf") for k in cmds}
        answers = {}
        for _ in range(a.repeat):
            for k, cmd in cmds.items():  # alternately
                t, out = _run(cmd, trees.get(k))
                best[k] = min(best[k], t)
                answers[k] = " ".join(line.strip() for line in out.splitlines() if "initial heading" in line)
        for k in cmds:
            print(f"{k:<28} {best[k]:7.3f} s   {answers[k]}")
        script = best["hand-written gtsam script"]
        print(f"ratio {best['northbench align (isam2)'] / script:.2f}x" + (f" (against: {best['northbench align (against)'] / script:.2f}x)" if a.against else ""))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
