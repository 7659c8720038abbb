"""`northbench align --follow -` on a stream fed as fast as it is read: real-time factor and memory.

    python benchmarks/follow_speed.py [--duration 7200] [--rate-hz 100] [--estimators isam2,ekf] [--bin 1]

A tactical 6°/s carousel log (simulated into a temporary folder) is piped into the real command
(``--every 60``); the real-time factor is data duration / wall time of the whole process (parsing
included). The follower's resident memory (VmRSS) is sampled every 0.2 s: reported at 10 %, 50 % and
100 % of the data, with the growth between 10 % and 100 % per hour of data.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def _rss_kb(pid: int) -> int | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except OSError:
        return None
    return None


def follow(log: Path, estimator: str, bin_s: float, duration: float) -> dict:
    cmd = [sys.executable, "-m", "northbench", "align", "--follow", "-", "--latitude", "40", "--grade", "tactical",
           "--estimator", estimator, "--bin", str(bin_s), "--every", "60", "--json-lines"]
    samples = []  # (data time reached, rss kB)
    t0 = time.perf_counter()
    with open(log, "rb") as f:
        p = subprocess.Popen(cmd, stdin=f, stdout=subprocess.PIPE, text=True)
        last_t = 0.0
        import json
        import os
        import selectors

        sel = selectors.DefaultSelector()
        sel.register(p.stdout, selectors.EVENT_READ)
        os.set_blocking(p.stdout.fileno(), False)
        buf = ""
        while True:
            for _ in sel.select(timeout=0.2):
                chunk = p.stdout.read()
                if chunk:
                    buf += chunk
                    *lines, buf = buf.split("\n")
                    for line in lines:
                        if line.strip():
                            last_t = json.loads(line)["time_s"]
            rss = _rss_kb(p.pid)
            if rss is not None:
                samples.append((last_t, rss))
            if p.poll() is not None:
                rest = p.stdout.read() or ""
                for line in (buf + rest).splitlines():
                    if line.strip():
                        last_t = json.loads(line)["time_s"]
                break
    wall = time.perf_counter() - t0
    if p.returncode != 0:
        raise SystemExit(f"{estimator}: exit {p.returncode}")

    def rss_at(frac):
        pts = [r for t, r in samples if t >= frac * duration - 60.0]
        return pts[0] if pts else samples[-1][1]

    r10, r50, r100 = rss_at(0.1), rss_at(0.5), samples[-1][1]
    return {"estimator": estimator, "wall_s": wall, "realtime_x": duration / wall, "rss_mb": (r10 / 1024, r50 / 1024, r100 / 1024),
            "growth_mb_per_h": (r100 - r10) / 1024 / (0.9 * duration / 3600.0), "last_time_s": last_t}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=7200.0)
    p.add_argument("--rate-hz", type=float, default=100.0)
    p.add_argument("--bin", type=float, default=1.0)
    p.add_argument("--estimators", default="isam2,ekf")
    a = p.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / "carousel.csv"
        subprocess.run([sys.executable, "-m", "northbench", "simulate", "--motion", "carousel", "--yaw-rate", "6", "--grade", "tactical", "--latitude", "40",
                        "--heading", "30", "--duration", str(a.duration), "--rate-hz", str(a.rate_hz), "--seed", "3", "-o", str(log), "-q"], check=True)
        print(f"{a.duration:g} s at {a.rate_hz:g} Hz, {a.bin:g}-s bins, piped into align --follow - (whole process)")
        for name in a.estimators.split(","):
            r = follow(log, name, a.bin, a.duration)
            print(f"  {name:6s} {r['wall_s']:7.2f} s wall  {r['realtime_x']:7.0f}x real time  RSS {r['rss_mb'][0]:.0f} / {r['rss_mb'][1]:.0f} / "
                  f"{r['rss_mb'][2]:.0f} MB at 10/50/100 %  ({r['growth_mb_per_h']:+.1f} MB per hour of data)  last answer t={r['last_time_s']:.0f} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
