"""Benchmark of issue 5: wall time of ``texfuse demo`` in a new process, cold and warm.

Cold: an empty numba cache (NUMBA_CACHE_DIR set to a new folder), so every
kernel compiles. Warm: the same cache again, so nothing compiles. Targets: warm
under 10 s, cold under 90 s.

Run:  python bench/demo.py [--repeat 3]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def demo_time(env, out: Path) -> float:
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "texfuse", "demo", "-o", str(out), "--overwrite", "-q"], env=env, check=True)
    return time.perf_counter() - t0


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp / "numba-cache"))
        cold = demo_time(env, tmp / "demo")
        warm = [demo_time(env, tmp / "demo") for _ in range(args.repeat)]
    print(f"texfuse demo, new process each run, {os.cpu_count()} cores")
    print(f"cold (empty numba cache, every kernel compiles): {cold:6.1f} s   (target < 90 s)")
    print(f"warm (numba cache filled), median of {args.repeat}:     {statistics.median(warm):6.1f} s   "
          f"(runs: {', '.join(f'{t:.1f}' for t in warm)}; target < 10 s)")


if __name__ == "__main__":
    main()
