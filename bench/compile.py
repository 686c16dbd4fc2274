"""Benchmark of issue 14's cold start: which kernels a first ``texfuse demo`` compiles, where, and for how long.

Runs ``texfuse demo`` in a new process on an empty numba cache, with a
listener on numba's compile events in every process of the run (the CLI's and
the compile-ahead process it spawns, ``texfuse._ahead``). Prints, per process,
the kernels it compiled, their compile CPU time and when its last compile
ended; the longest compiles; and the kernels both processes compiled (work
done twice: the parent got to a kernel while the other process was still
compiling it). Nested compiles (a helper inside its kernel, numba's own
implementations) count in the kernel that called them.

Run:  python bench/compile.py [--top 12] [--src /work/main/src] [--timeline]
"""

from __future__ import annotations

import argparse
import collections
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SRC = str(Path(__file__).resolve().parents[1] / "src")

# loaded by every process of the run (its folder is first on PYTHONPATH): one line per finished compile
LISTENER = '''
import os, time
from numba.core import event

class _Compiles(event.Listener):
    def __init__(self):
        self.started = {}

    def on_start(self, ev):
        self.started[id(ev.data["dispatcher"]), str(ev.data["args"])] = time.process_time()

    def on_end(self, ev):
        cpu0 = self.started.pop((id(ev.data["dispatcher"]), str(ev.data["args"])), None)
        if cpu0 is None:
            return
        f = getattr(ev.data["dispatcher"], "py_func", None)
        name = f"{f.__module__}.{f.__qualname__}" if f is not None else str(ev.data["dispatcher"])
        with open(os.path.join(os.environ["TEXFUSE_COMPILE_LOG"], f"{os.getpid()}.tsv"), "a") as out:
            out.write(f"{time.time():.3f}\\t{time.process_time() - cpu0:.3f}\\t{len(self.started)}\\t{name}\\n")

event.register("numba:compile", _Compiles())
'''


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--top", type=int, default=12, help="how many of the longest compiles to list")
    ap.add_argument("--src", default=SRC, help="the source tree to time (default: this checkout's src)")
    ap.add_argument("--timeline", action="store_true", help="also list each process's compiles in order, with end times")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        (tmp / "site").mkdir()
        (tmp / "site" / "sitecustomize.py").write_text(LISTENER)
        (tmp / "log").mkdir()
        env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp / "numba-cache"), TEXFUSE_COMPILE_LOG=str(tmp / "log"),
                   PYTHONPATH=os.pathsep.join([str(tmp / "site"), args.src]))
        t0 = time.time()
        cli = subprocess.Popen([sys.executable, "-m", "texfuse", "demo", "-o", str(tmp / "demo"), "-q"], env=env)
        if cli.wait() != 0:
            sys.exit(f"texfuse demo failed (exit status {cli.returncode})")
        wall = time.time() - t0
        processes = {}
        for path in sorted((tmp / "log").glob("*.tsv")):
            rows = [line.split("\t") for line in path.read_text().splitlines()]
            # top-level compiles only (nothing else was compiling in that process when it ended)
            processes[path.stem] = [(float(end) - t0, float(cpu), name) for end, cpu, depth, name in rows if depth == "0"]
    cli_pid = str(cli.pid)
    print(f"cold texfuse demo, empty numba cache: {wall:.1f} s wall, {len(processes)} processes that compiled")
    for pid, compiles in processes.items():
        role = "the CLI" if pid == cli_pid else "compile-ahead"
        print(f"  {role:14s} {len(compiles):3d} kernels, {sum(c for _, c, _ in compiles):5.1f} s CPU compiling, "
              f"last compile ended at {max(e for e, _, _ in compiles):5.1f} s")
    if args.timeline:
        for pid, compiles in processes.items():
            print(f"  timeline of {'the CLI' if pid == cli_pid else 'compile-ahead'} (end s, CPU s):")
            for end, c, name in sorted(compiles):
                print(f"    {end:5.1f}  {c:5.2f}  {name.removeprefix('texfuse._kernels.')}")
    longest = sorted(((c, name, pid) for pid, compiles in processes.items() for _, c, name in compiles), reverse=True)
    print(f"the {args.top} longest compiles (CPU s):")
    for c, name, pid in longest[:args.top]:
        print(f"  {c:5.2f}  {name.removeprefix('texfuse._kernels.')}" + ("" if pid == cli_pid else "  (compile-ahead)"))
    seen = collections.defaultdict(collections.Counter)  # kernel -> {process: CPU s}
    for pid, compiles in processes.items():
        for _, c, name in compiles:
            seen[name][pid] += c
    twice = {name: min(by.values()) for name, by in seen.items() if len(by) > 1}
    print(f"compiled by both processes: {len(twice)} kernels, {sum(twice.values()):.1f} s CPU done twice"
          + "".join(f"\n  {c:5.2f}  {name.removeprefix('texfuse._kernels.')}"
                    for name, c in sorted(twice.items(), key=lambda kv: -kv[1])))


if __name__ == "__main__":
    main()
