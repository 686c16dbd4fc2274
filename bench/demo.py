"""Benchmark of issues 5 and 14: wall and CPU time of ``texfuse demo`` in a new process, cold and warm.

Cold: an empty numba cache (NUMBA_CACHE_DIR set to a new folder), so every
kernel compiles. Warm: the same cache again, so nothing compiles. Targets
(issue 14): cold under 15 s, warm under 2.5 s. The CPU time (user + system of
the child) is printed beside the wall time: on a busy machine it is the
steadier figure. With ``--baseline SRC`` another source tree (e.g. main's
``src``) is timed too, alternated with this one.

Run:  python bench/demo.py [--repeat 3] [--baseline /work/main/src]
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SRC = str(Path(__file__).resolve().parents[1] / "src")


def demo_time(env, out: Path) -> tuple[float, float]:
    """(wall, CPU) seconds of one ``texfuse demo`` in a new process."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "texfuse", "demo", "-o", str(out), "--overwrite", "-q"], env=env, check=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--baseline", metavar="SRC", help="another source tree to time beside this one")
    args = ap.parse_args()
    trees = {"texfuse": SRC} if args.baseline is None else {"baseline": args.baseline, "texfuse": SRC}
    cold = {name: None for name in trees}
    warm = {name: [] for name in trees}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        envs = {name: dict(os.environ, NUMBA_CACHE_DIR=str(tmp / f"numba-cache-{name}"), PYTHONPATH=src)
                for name, src in trees.items()}
        for name in trees:
            cold[name] = demo_time(envs[name], tmp / f"demo-{name}")
        for _ in range(args.repeat):
            for name in trees:
                warm[name].append(demo_time(envs[name], tmp / f"demo-{name}"))
    print(f"texfuse demo, new process each run, {os.cpu_count()} cores, load average "
          + ", ".join(f"{x:.1f}" for x in os.getloadavg()))
    for name in trees:
        w, c = cold[name]
        print(f"{name:8s} cold (empty numba cache, every kernel compiles): {w:6.1f} s wall, {c:6.1f} s CPU"
              "   (target < 15 s)")
        ws = [x for x, _ in warm[name]]
        cs = [x for _, x in warm[name]]
        print(f"{name:8s} warm (numba cache filled), median of {args.repeat}: {statistics.median(ws):6.1f} s wall, "
              f"{statistics.median(cs):6.1f} s CPU (runs: {', '.join(f'{t:.1f}' for t in ws)}; target < 2.5 s)")


if __name__ == "__main__":
    main()
