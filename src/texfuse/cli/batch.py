"""Run the whole job (`texfuse run`) over a manifest of jobs, on every local core or on a Dask cluster.

Examples:
  texfuse batch jobs.toml -o out/                     # local worker processes, one per core
  texfuse batch jobs.csv -o out/ --workers 4
  texfuse batch jobs.toml -o out/ --scheduler tcp://scheduler-host:8786
  texfuse batch jobs.toml -o out/ --scheduler local:2  # a 2-process Dask cluster on 127.0.0.1
  texfuse batch jobs.toml -o out/ --dry-run           # check every job, say what would run

Job NAME writes out/NAME/ exactly as `texfuse run` does. A TOML manifest has
a [defaults] table and one [[job]] table per job; each key is a key of
`texfuse run --config` (at the top level or in [mesh], [fusion], [mapping],
[render]); a job's keys override the defaults:

  [defaults]
  primitive = "torus"
  [defaults.render]
  size = "512x512"

  [[job]]
  name = "bricks"
  images = ["bricks/a.png", "bricks/b.png", "bricks/c.png"]

  [[job]]
  name = "statue"
  images = ["statue/1.jpg", "statue/2.jpg"]
  mesh = "statue/statue.obj"
  [job.fusion]
  min_region = 50

A CSV manifest has a header line naming the columns (name, images, mesh,
primitive, and any other option key), then one line per job; images and other
lists are separated by ';', an empty cell is not given, values are written as
on the command line:

  name,images,mesh,primitive,min_region,size
  bricks,bricks/a.png;bricks/b.png;bricks/c.png,,torus,,512x512
  statue,statue/1.jpg;statue/2.jpg,statue/statue.obj,,50,

Relative paths are relative to the manifest's folder. Every job is checked
before any runs; a bad manifest (a duplicate or unsafe name, an unknown key, a
bad value, a missing file) is exit status 2 and runs nothing. A failing job does
not stop the others. out/batch.csv and out/batch.json get one row per job
(name, status done/failed/skipped, seconds, regions, mapped segments, error).
A re-run skips the jobs that finished with the same inputs (sha256), mesh and
parameters; --force redoes them. Exit status 0 when every job is done or
skipped, 1 when some failed, 2 for a bad manifest, 130 when interrupted
(finished jobs stay; no half-written folder is left).

With --scheduler, only paths travel to the workers: every Dask worker must see
the same files under the same paths, and have texfuse installed.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path


def add_arguments(parser) -> None:
    parser.add_argument("manifest", type=Path, metavar="MANIFEST", help="the jobs: a .toml or .csv file")
    parser.add_argument("-o", "--output", default=None, metavar="DIR",
                        help="the batch folder: job NAME writes DIR/NAME/ (required)")
    parser.add_argument("--workers", type=int, default=None, metavar="N",
                        help="local worker processes, one job each at a time (default: the number of cores)")
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="run on the dask.distributed scheduler at ADDRESS, or local:N for a cluster of N "
                             'processes on 127.0.0.1 (pip install "texfuse[dask]")')
    parser.add_argument("--force", action="store_true", help="redo the jobs that already finished")
    parser.add_argument("--dry-run", action="store_true", help="check the manifest and print what would run")
    parser.add_argument("--json", action="store_true", help="print batch.json on stdout")


class BatchBar:
    """``run_batch``'s progress: a rich bar over jobs on a terminal, one line per finished job."""

    def __init__(self, quiet: bool = False, console=None):
        from rich.console import Console

        self.quiet = quiet
        self.console = console or Console(file=sys.stderr, highlight=False)
        self.bar = self.task = None
        if not quiet and self.console.is_terminal:
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

            self.bar = Progress(TextColumn("  jobs"), BarColumn(), MofNCompleteColumn(),
                                TextColumn("{task.fields[status]}"), TimeElapsedColumn(),
                                TextColumn("{task.fields[left]}"), console=self.console, transient=True,
                                refresh_per_second=2)

    def __call__(self, counts: dict, row) -> None:
        if row is not None and not self.quiet:
            if row["status"] == "done":
                self.console.print(f"  done    {row['name']:<24} {row['seconds']:8.1f} s  {row['regions']} regions, "
                                   f"{row['mapped_segments']} mapped", markup=False)
            else:
                self.console.print(f"  {row['status']:<7} {row['name']:<24} {row['error']}", markup=False)
        if self.bar is None:
            return
        finished = counts["done"] + counts["failed"] + counts["skipped"]
        status = f"{counts['done']} done, {counts['failed']} failed, {counts['running']} running"
        if counts["skipped"]:
            status += f", {counts['skipped']} skipped"
        left = "" if counts["eta"] is None else f"about {_duration(counts['eta'])} left"
        if self.task is None:
            self.bar.start()
            self.task = self.bar.add_task("jobs", total=counts["total"], status=status, left=left)
        self.bar.update(self.task, completed=finished, status=status, left=left)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.stop()


def _duration(seconds: float) -> str:
    seconds = max(0, int(round(seconds)))
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


def run(args) -> int:
    from ..batch import check_batch_output, plan_batch, read_manifest, run_batch
    from ..errors import TexfuseError
    from . import emit_json

    if args.output is None or not args.output.strip():
        raise TexfuseError("no output folder: give -o/--output DIR (job NAME writes DIR/NAME/; '.' is the "
                           "current folder)" + (", not an empty name" if args.output is not None else ""))
    if args.workers is not None and args.scheduler is not None:
        raise TexfuseError("give --workers (local processes) or --scheduler (Dask), not both")
    if args.workers is not None and args.workers < 1:
        raise TexfuseError(f"--workers must be an integer >= 1, got {args.workers}")
    jobs = read_manifest(args.manifest)
    out = Path(args.output)
    if args.dry_run:
        check_batch_output(out.absolute(), jobs, [args.manifest])
        planned = plan_batch(jobs, out.absolute(), args.force)
        if args.json:
            emit_json([{"name": p.job.name, "action": p.action, "reason": p.reason} for p in planned], written=False)
        elif not args.quiet:
            width = max(len(p.job.name) for p in planned)
            for p in planned:
                print(f"{p.job.name:<{width}}  {p.action:<4}  {p.reason}")
        return 0
    bar = BatchBar(quiet=args.quiet or args.json)
    stopped = None
    try:
        t0 = time.perf_counter()
        result = run_batch(jobs, out, workers=args.workers, scheduler=args.scheduler, force=args.force,
                           protect=[args.manifest], progress=bar, info={"manifest": str(args.manifest)})
    except KeyboardInterrupt as exc:
        stopped = exc.with_traceback(None)  # let go of the frames that hold the stopped pool
    finally:
        bar.close()
    if stopped is not None:
        import gc

        gc.collect()  # the pool's queues and locks are released now: the CLI leaves by os._exit
        raise stopped
    if args.json:
        import json

        emit_json(json.loads((result.output / "batch.json").read_text(encoding="utf-8")))
    elif not args.quiet:
        c = result.counts
        parts = [f"{c[s]} {s}" for s in ("done", "skipped", "failed") if c[s]]
        bar.console.print(f"texfuse: {len(result.rows)} jobs: {', '.join(parts)}; "
                          f"{time.perf_counter() - t0:.1f} s; wrote {out / 'batch.csv'}", markup=False)
    return result.exit_status
