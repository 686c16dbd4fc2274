"""Benchmark of issue 13: ``texfuse batch`` over 16 jobs, on the local pool and on a Dask LocalCluster.

Each job fuses three 1024 x 1024 captures (``texfuse.data.focus_stack`` of a
scikit-image photograph; the photograph and the seed vary by job) and maps
them onto a torus with run's defaults (768 x 768 renders, two lights). The
inputs are written once to a temporary folder. Timed, each into a fresh batch
folder, worker start-up included (what ``texfuse batch`` costs): the local
pool with 1 and with 2 workers, a LocalCluster on 127.0.0.1 with 1 and with 2
workers, and, for reference, the pool and a LocalCluster with 1 worker of 1
numba thread (a single worker runs cores // workers threads, here all of them). The numba
cache is warmed first. The configurations alternate in
order across repeats; medians are printed.

Targets: at least 1.7 x from 1 to 2 workers on the pool and on Dask; the
per-job overhead of Dask over the pool under 10 %.

Run:  python bench/batch.py [--repeat 3] [--jobs 16] [--size 1024]
"""

from __future__ import annotations

import argparse
import collections
import shutil
import statistics
import tempfile
import time
from pathlib import Path


def make_inputs(folder: Path, size: int) -> dict:
    """photo name -> its three capture paths, written once."""
    from PIL import Image

    from texfuse.data import PHOTOS, focus_stack, photo

    paths = {}
    for name in PHOTOS:
        paths[name] = []
        for k, img in enumerate(focus_stack(photo(name, size), 3)):
            path = folder / f"{name}{k}.png"
            Image.fromarray(img).save(path)
            paths[name].append(path)
    return paths


def write_manifest(folder: Path, inputs: dict, jobs: int) -> Path:
    names = list(inputs)
    lines = ['[defaults]\nprimitive = "torus"\n']
    for k in range(jobs):
        name = names[k % len(names)]
        seed = ("max", "min")[(k // len(names)) % 2]
        images = ", ".join(f'"{p.name}"' for p in inputs[name])
        lines.append(f'[[job]]\nname = "job{k:02d}-{name}-{seed}"\nimages = [{images}]\n'
                     f'[job.fusion]\nseed = "{seed}"\n')
    path = folder / "bench.toml"
    path.write_text("\n".join(lines))
    return path


def one_run(jobs, out: Path, threads=None, **backend):
    """(wall seconds, rows) of one batch into a fresh folder; ``threads``: workers (pool or Dask) with that many each."""
    import contextlib

    from texfuse.batch import process_pool, run_batch

    shutil.rmtree(out, ignore_errors=True)
    t0 = time.perf_counter()
    from texfuse.batch import dask_client

    if threads and "scheduler" in backend:  # a LocalCluster of workers with that many threads, started in the time
        with dask_client(backend.pop("scheduler"), threads) as client:
            result = run_batch(jobs, out, client=client, **backend)
    else:
        with process_pool(backend.pop("workers"), threads) if threads else contextlib.nullcontext() as pool:
            result = run_batch(jobs, out, pool=pool, **backend)
    wall = time.perf_counter() - t0
    bad = [r for r in result.rows if r["status"] != "done"]
    if bad:
        raise SystemExit(f"bench: job {bad[0]['name']} {bad[0]['status']}: {bad[0]['error']}")
    return wall, result.rows


def _burn(seconds: float) -> float:
    """Spin for ``seconds`` of wall time; return the CPU time this process got."""
    t0, c0 = time.perf_counter(), time.process_time()
    while time.perf_counter() - t0 < seconds:
        pass
    return time.process_time() - c0


def machine_share(seconds: float = 3.0) -> tuple[float, float]:
    """Cores the machine gives us now: CPU time of 1, then of 2, spinning processes over their wall time."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    out = []
    for n in (1, 2):
        with ProcessPoolExecutor(n, mp_context=multiprocessing.get_context("spawn")) as pool:
            out.append(sum(pool.map(_burn, [seconds] * n)) / seconds)
    return out[0], out[1]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--jobs", type=int, default=16)
    ap.add_argument("--size", type=int, default=1024)
    args = ap.parse_args()

    from texfuse.batch import cores, read_manifest

    configs = [("local pool", 1, {"workers": 1}), ("local pool", 2, {"workers": 2}),
               ("Dask LocalCluster", 1, {"scheduler": "local:1"}), ("Dask LocalCluster", 2, {"scheduler": "local:2"}),
               ("pool, 1 thread", 1, {"workers": 1, "threads": 1}),
               ("Dask, 1 thread", 1, {"scheduler": "local:1", "threads": 1})]
    share_before = machine_share()
    walls = collections.defaultdict(list)
    rows_of = collections.defaultdict(list)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        jobs = read_manifest(write_manifest(tmp, make_inputs(tmp, args.size), args.jobs))
        one_run(jobs[:2], tmp / "warm", workers=2)  # fills the numba cache (nothing compiles below)
        for rep in range(args.repeat):
            order = configs if rep % 2 == 0 else configs[::-1]
            for label, n, backend in order:
                wall, rows = one_run(jobs, tmp / "out", **dict(backend))
                walls[label, n].append(wall)
                rows_of[label, n].append(rows)
                print(f"  run {rep + 1}: {label:<18} {n} worker{'s' if n > 1 else ' '}  {wall:7.1f} s", flush=True)

    share_after = machine_share()
    med = {key: statistics.median(v) for key, v in walls.items()}
    print()
    print(f"texfuse batch: {args.jobs} jobs of three {args.size}x{args.size} inputs on a torus (768x768 renders, "
          f"2 lights), {cores()} cores, worker start-up included; medians of {args.repeat} runs.")
    if min(share_before[1], share_after[1]) < 0.95 * min(2, cores()):  # the spinning processes did not get the cores
        print("The machine was busy (other processes took some of the cores): the numbers are noisy.")
    print(f"Cores the machine gave to 1 and to 2 spinning processes: {share_before[0]:.2f} and {share_before[1]:.2f} "
          f"before the runs, {share_after[0]:.2f} and {share_after[1]:.2f} after (2.00 for 2 on an idle machine: "
          "the most 2 workers can gain here).")
    print("job s, job CPU s: median wall and CPU time (all threads) of a job in its worker; CPU share: the jobs'")
    print("CPU time over wall x cores, what the batch got of the machine (100 % on an idle one).")
    print(f"{'backend':<18} {'workers':>7} {'wall s':>8} {'job s':>7} {'job CPU s':>9} {'threads':>7} {'CPU share':>9}"
          "   runs (s)")
    cpu = {}
    for label, n, _ in configs:
        rows = [r for run in rows_of[label, n] for r in run]
        job_s = statistics.median(r["seconds"] for r in rows)
        cpu[label, n] = statistics.median(r["cpu_seconds"] for r in rows)
        threads = sorted({r["numba_threads"] for r in rows})
        share = statistics.median(sum(r["cpu_seconds"] for r in run) / (w * cores())
                                  for run, w in zip(rows_of[label, n], walls[label, n]))
        print(f"{label:<18} {n:>7} {med[label, n]:8.1f} {job_s:7.1f} {cpu[label, n]:9.2f} "
              f"{','.join(map(str, threads)):>7} {100 * share:8.0f}%   "
              + ", ".join(f"{w:.1f}" for w in walls[label, n]))
    for label in ("local pool", "Dask LocalCluster"):
        print(f"speed-up 1 -> 2 workers, {label}: {med[label, 1] / med[label, 2]:.2f} x   (target >= 1.7 x)")
    for label, one in (("local pool", "pool, 1 thread"), ("Dask LocalCluster", "Dask, 1 thread")):
        print(f"speed-up 1 worker of 1 thread -> 2 workers, {label}: {med[one, 1] / med[label, 2]:.2f} x   (the "
              f"process scaling alone: every worker has 1 thread; a single worker runs {cores()} by default)")
    for n in (1, 2):
        extra = med["Dask LocalCluster", n] - med["local pool", n]
        print(f"Dask over the pool, {n} worker{'s' if n > 1 else ''}: {extra * n / args.jobs:+.2f} s per job "
              f"({100 * extra / med['local pool', n]:+.1f} %)   (target < 10 %)")
    for n in (1, 2):
        print(f"Dask over the pool in a job's own CPU time, {n} worker{'s' if n > 1 else ''}: "
              f"{100 * (cpu['Dask LocalCluster', n] / cpu['local pool', n] - 1):+.1f} %   (independent of the load)")
    print("peak memory per worker process (VmHWM, MiB; reset at each job's start, the largest over its jobs):")
    for label, n, _ in configs[:4]:
        per_worker = collections.defaultdict(float)
        for r in rows_of[label, n][-1]:
            per_worker[r["worker"].rsplit(":", 1)[1]] = max(per_worker[r["worker"].rsplit(":", 1)[1]],
                                                             r["peak_rss_mib"] or 0.0)
        shown = ", ".join(f"pid {pid} {mib:.0f}" for pid, mib in sorted(per_worker.items()))
        print(f"  {label:<18} {n} worker{'s' if n > 1 else ' '}: {shown}")


if __name__ == "__main__":
    main()
