"""`northbench align` (isam2) against a hand-written gtsam script on the same log, whole process each.

    python benchmarks/align_speed.py [--repeat 5] [--log LOG.csv]

The log (default: a 10-min, 100-Hz tactical 6°/s carousel, heading 30°, simulated into a temporary
folder) is aligned by ``northbench align LOG --latitude 40 --grade tactical`` and by
``benchmarks/handwritten_gtsam.py`` (per-sample AHRS preintegration, batch LM, four starts), timed
alternately as fresh interpreters (bytecode cached, as in a user's shell: ``benchmarks.user_env``),
best of ``--repeat``; both answers are printed beside the times.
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


def _run(cmd: list[str]) -> tuple[float, str]:
    t0 = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True, check=True, env=user_env())
    return time.perf_counter() - t0, r.stdout


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeat", type=int, default=5)
    p.add_argument("--log", type=Path)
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
        best = {k: float("inf") for k in cmds}
        answers = {}
        for _ in range(a.repeat):
            for k, cmd in cmds.items():  # alternately
                t, out = _run(cmd)
                best[k] = min(best[k], t)
                answers[k] = " ".join(line.strip() for line in out.splitlines() if "initial heading" in line)
        for k in cmds:
            print(f"{k:<28} {best[k]:7.3f} s   {answers[k]}")
        print(f"ratio {best['northbench align (isam2)'] / best['hand-written gtsam script']:.2f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
