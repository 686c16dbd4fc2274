"""Benchmark of issues 5 and 14: wall and CPU time of ``texfuse demo`` in a new process, cold and warm.

Cold: an empty numba cache (NUMBA_CACHE_DIR set to a new folder), so every
kernel compiles. Warm: the same cache again, so nothing compiles. Targets
(issue 14): cold under 15 s, warm under 2.5 s. The CPU time (user + system of
the child) is printed beside the wall time: on a busy machine it is the
steadier figure. With ``--baseline SRC`` another source tree (e.g. main's
``src``) is timed too, alternated with this one. A cold run's time moves by a
quarter from one run to the next on a shared machine, so cold runs are
repeated too (``--cold-repeat``, each on a new empty cache), and with a
baseline the median of the paired ratios is printed.

Run:  python bench/demo.py [--repeat 3] [--cold-repeat 3] [--baseline /work/main/src]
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
    ap.add_argument("--repeat", type=int, default=3, help="warm runs of each tree")
    ap.add_argument("--cold-repeat", type=int, default=3, help="cold runs of each tree, each on a new empty cache")
    ap.add_argument("--baseline", metavar="SRC", help="another source tree to time beside this one")
    args = ap.parse_args()
    trees = {"texfuse": SRC} if args.baseline is None else {"baseline": args.baseline, "texfuse": SRC}
    cold = {name: [] for name in trees}
    warm = {name: [] for name in trees}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)

        def env(name, src, run):
            return dict(os.environ, NUMBA_CACHE_DIR=str(tmp / f"numba-cache-{name}-{run}"), PYTHONPATH=src)

        for run in range(args.cold_repeat):
            for name, src in trees.items():
                cold[name].append(demo_time(env(name, src, run), tmp / f"demo-{name}"))
        for _ in range(args.repeat):  # on the cache the last cold run filled
            for name, src in trees.items():
                warm[name].append(demo_time(env(name, src, args.cold_repeat - 1), tmp / f"demo-{name}"))
    print(f"texfuse demo, new process each run, {os.cpu_count()} cores, load average "
          + ", ".join(f"{x:.1f}" for x in os.getloadavg()))
    for name in trees:
        ws, cs = [x for x, _ in cold[name]], [x for _, x in cold[name]]
        print(f"{name:8s} cold (empty numba cache, every kernel compiles), median of {args.cold_repeat}: "
              f"{statistics.median(ws):6.1f} s wall, {statistics.median(cs):6.1f} s CPU "
              f"(runs: {', '.join(f'{t:.1f}' for t in ws)}; target < 15 s)")
    if args.baseline is not None:
        ratios = [b[0] / t[0] for b, t in zip(cold["baseline"], cold["texfuse"])]
        print(f"cold: baseline / texfuse, median of the paired ratios: {statistics.median(ratios):.2f} x (wall), "
              f"{statistics.median(b[1] / t[1] for b, t in zip(cold['baseline'], cold['texfuse'])):.2f} x (CPU)")
    for name in trees:
        ws = [x for x, _ in warm[name]]
        cs = [x for _, x in warm[name]]
        print(f"{name:8s} warm (numba cache filled), median of {args.repeat}: {statistics.median(ws):6.1f} s wall, "
              f"{statistics.median(cs):6.1f} s CPU (runs: {', '.join(f'{t:.1f}' for t in ws)}; target < 2.5 s)")


if __name__ == "__main__":
    main()
