"""``texfuse batch``: the ``run`` job over a manifest, on local worker processes or a Dask cluster.

A manifest lists jobs: a TOML file with a ``[defaults]`` table and one
``[[job]]`` table per job, or a CSV file with one row per job. Each job has a
``name``, ``images``, ``mesh`` or ``primitive``, and any option of ``texfuse
run`` under the keys of ``run --config`` (``texfuse.config``). Every job is
checked before any runs (:func:`texfuse.manifest.read_manifest`, exported
here). Job ``NAME`` writes ``OUT/NAME/`` through ``pipeline.run_job``,
exactly as ``texfuse run`` does.

What is guaranteed:

- Workers are processes started by ``spawn``, never ``fork``. Each runs one
  job at a time, with ``NUMBA_NUM_THREADS`` set before it imports numba so
  that workers x threads does not exceed the cores.
- A failing job does not stop the others; ``OUT/batch.csv`` and
  ``OUT/batch.json`` hold one row per job (status ``done``, ``failed``,
  ``skipped``, or ``interrupted`` after Ctrl-C).
- A re-run skips a job whose ``OUT/NAME/report.json`` exists and whose record
  ``OUT/.texfuse-batch/NAME.json`` holds the same inputs (sha256 of each image
  and of the mesh file) and parameters; ``force`` redoes it. The record is
  removed before a job runs and written only once its folder is complete.
- Ctrl-C (or SIGTERM) stops the workers; each removes the folder it was
  building (``texfuse.outputs``), finished jobs stay, and the folders of
  workers that were killed outright are removed by the next run.

Only the standard library is imported at module level: a spawned worker
imports this module before it sets its thread counts, and numpy and numba
must load after that.
"""

from __future__ import annotations

import collections
import contextlib
import csv
import dataclasses
import io
import json
import os
import signal
import socket
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from .errors import TexfuseError
from .manifest import RESERVED, BatchJob, read_manifest

__all__ = ["BatchJob", "BatchResult", "read_manifest", "plan_batch", "run_batch", "run_one", "cores", "process_pool",
           "dask_client",
           "STATUSES", "CSV_COLUMNS"]

#: a job's status in batch.csv
STATUSES = ("done", "failed", "skipped", "interrupted")
#: the columns of batch.csv (batch.json's rows have these and a few more)
CSV_COLUMNS = ("name", "status", "seconds", "regions", "mapped_segments", "error")
#: the folder in OUT that holds the per-job records and the lock
RECORDS = ".texfuse-batch"
#: batch.csv / batch.json are rewritten at most this often while jobs run (seconds)
WRITE_INTERVAL = 5.0


def cores() -> int:
    """The cores this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


# ---------------------------------------------------------------------------
# resuming: what a job's inputs were

def sha256(path, chunk: int = 1 << 20) -> str:
    """The sha256 of a file, hex."""
    import hashlib

    h = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(chunk):
            h.update(block)
    return h.hexdigest()


def mesh_files(job) -> list:
    """The mesh file of a job and the files it reads (an OBJ's MTL and maps, a glTF's buffers), those that exist."""
    from .outputs import referenced_files

    if job.mesh.mesh is None:
        return []
    return [Path(job.mesh.mesh), *(p for p in referenced_files(job.mesh.mesh) if p.is_file())]


def job_key(job) -> dict:
    """What a finished job must match to be skipped: input and mesh digests, and every parameter.

    Files count by their content (sha256), not their path or time: a moved
    or touched input does not make a job run again.
    """
    parameters = job.parameters()
    parameters["mesh"] = dict(parameters["mesh"], mesh=None)
    return {"images": [sha256(p) for p in job.images],
            "mesh": [sha256(p) for p in mesh_files(job)] or None,
            "parameters": json.loads(json.dumps(parameters))}


def _record_path(out: Path, name: str) -> Path:
    return out / RECORDS / f"{name}.json"


@dataclass(frozen=True)
class Planned:
    """What a batch run does with one job: ``run`` (new), ``redo`` (its folder is replaced) or ``skip``."""

    job: BatchJob
    action: str
    reason: str
    row: dict | None = None  # the batch row of a skipped job


def _finished_row(name: str, report: dict, status: str, seconds: float = 0.0) -> dict:
    return {"name": name, "status": status, "seconds": round(float(seconds), 3),
            "regions": int(report["fusion"]["regions"]), "mapped_segments": int(report["mapping"]["matched_count"]),
            "error": ""}


def plan_batch(jobs, out, force: bool = False) -> list[Planned]:
    """Decide, for each job, whether it runs, is redone or is skipped (see the module docstring)."""
    out = Path(out)
    planned = []
    for bj in jobs:
        folder = out / bj.name
        if not folder.exists():
            planned.append(Planned(bj, "run", "new"))
            continue
        if force:
            planned.append(Planned(bj, "redo", "--force"))
            continue
        try:
            record = json.loads(_record_path(out, bj.name).read_text(encoding="utf-8"))
            report = json.loads((folder / "report.json").read_text(encoding="utf-8"))
        except (OSError, ValueError):
            planned.append(Planned(bj, "redo", "no record of a finished run"))
            continue
        try:
            same = record.get("key") == job_key(bj.job)
            row = _finished_row(bj.name, report, "skipped") if same else None
        except (OSError, KeyError, TypeError, ValueError, AttributeError):
            same, row = False, None
        planned.append(Planned(bj, "skip", "finished, same inputs and parameters", row) if same
                       else Planned(bj, "redo", "inputs or parameters changed"))
    return planned


# ---------------------------------------------------------------------------
# one job, in a worker

#: the environment this process started with (Dask's nanny adds to os.environ)
_USER_ENVIRON = dict(os.environ)
_IN_POOL = False  # True in the workers of the local process pool
_RUNNING = False  # a job is running in this process
_STOPPING = False  # a pool worker was told to stop and is removing its job's folder


def _thread_environment(threads: int) -> dict:
    """The environment a worker with ``threads`` threads runs with (numba's, and the BLAS ones unless set)."""
    env = {"NUMBA_NUM_THREADS": str(threads)}
    for key in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        env[key] = os.environ.get(key, str(threads))
    return env


def _on_signal(signum, frame):
    """SIGTERM, SIGINT, SIGHUP in a pool worker: abort the job (its folder is removed), or exit when idle.

    Ctrl-C reaches the workers and then the batch terminates them: a second
    signal while the job cleans up is ignored, so the cleanup completes.
    """
    global _STOPPING
    if not _RUNNING:
        os._exit(128 + signum)
    if not _STOPPING:
        _STOPPING = True
        raise KeyboardInterrupt(signum)


def _unraisable(info) -> None:
    """An interrupt raised where Python can only ignore it (a ctypes callback of numba's compiler): send it again.

    The signal is delivered anew once the callback has returned, so the job
    still stops and removes its folder, and nothing is printed.
    """
    global _STOPPING
    if isinstance(info.exc_value, KeyboardInterrupt):
        import threading

        _STOPPING = False
        signum = info.exc_value.args[0] if info.exc_value.args else signal.SIGTERM
        # from another thread, a moment later: sent from here, it would be raised in this hook, and ignored again
        threading.Timer(0.05, os.kill, (os.getpid(), int(signum))).start()
        return
    sys.__unraisablehook__(info)


def _init_worker(threads: int) -> None:
    """Initializer of a local pool worker: thread counts before numpy or numba load, and the signal handlers."""
    global _IN_POOL
    _IN_POOL = True
    os.environ.update(_thread_environment(threads))
    if "numba" in sys.modules:  # the main module imported it: the variable came too late; set it directly
        import numba

        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    for sig in (signal.SIGTERM, signal.SIGINT, getattr(signal, "SIGHUP", None)):
        if sig is not None:
            signal.signal(sig, _on_signal)
    sys.unraisablehook = _unraisable


def _peak_mib(reset: bool = False) -> float | None:
    """This process's peak resident memory (VmHWM) in MiB; ``reset`` starts it anew (Linux)."""
    if reset:
        with contextlib.suppress(OSError):
            with open("/proc/self/clear_refs", "w") as f:
                f.write("5")
        return None
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return round(int(line.split()[1]) / 1024, 1)
    except (OSError, ValueError, IndexError):
        pass
    return None


def _one_line(exc: BaseException) -> str:
    """A job's error as one line."""
    if isinstance(exc, TexfuseError):
        text = str(exc)
    elif isinstance(exc, MemoryError):
        text = "not enough memory for this job (try smaller images or fewer faces)"
    elif isinstance(exc, OSError):
        where = f"'{exc.filename}': " if getattr(exc, "filename", None) else ""
        text = f"{where}{exc.strerror or exc}"
    else:
        text = f"internal error: {type(exc).__name__}: {exc}"
    return " ".join(text.split())


def run_one(task: dict) -> dict:
    """Run one job (``pipeline.run_job``) and return its batch row; the worker function of every backend.

    ``task`` holds ``name``, ``job`` (a :class:`texfuse.config.Job` whose
    ``output`` is ``OUT/NAME``), ``record`` (the record's path) and
    ``protect`` (paths the folder must not hold). Errors become the row's
    ``error``; nothing but an interrupt leaves this function as an exception.
    """
    global _RUNNING
    t0, cpu0 = time.perf_counter(), time.process_time()
    _peak_mib(reset=True)
    row = {"name": task["name"], "status": "failed", "seconds": 0.0, "regions": None, "mapped_segments": None,
           "error": ""}
    _RUNNING = True
    try:
        from ._io import save_text
        from .outputs import remove_leftovers
        from .pipeline import run_job

        job, record = task["job"], Path(task["record"])
        remove_leftovers(Path(job.output).parent)  # a retried job: the folders of the worker that died on it
        record.unlink(missing_ok=True)  # a folder replaced without its new record must not look finished
        key = job_key(job)
        result = run_job(job, protect=task.get("protect", ()))
        save_text(record, json.dumps({"name": task["name"], "key": key, "inputs": list(job.images),
                                      "mesh": job.mesh.mesh, "texfuse": result.report.get("texfuse"),
                                      "finished": time.strftime("%Y-%m-%dT%H:%M:%S%z")}, indent=1) + "\n")
        row.update(_finished_row(task["name"], result.report, "done"))
    except KeyboardInterrupt:
        if _IN_POOL:  # the staged folder is gone by now; leave without the pool's traceback
            os._exit(130)
        raise
    except Exception as exc:  # noqa: BLE001 - a failing job (MemoryError too) is a row, never the end of the batch
        row["error"] = _one_line(exc)
    finally:
        _RUNNING = False
    import numba

    row["seconds"] = round(time.perf_counter() - t0, 3)
    row["cpu_seconds"] = round(time.process_time() - cpu0, 3)  # all threads of the worker
    row["peak_rss_mib"] = _peak_mib()
    row["numba_threads"] = int(numba.get_num_threads())
    row["worker"] = f"{socket.gethostname()}:{os.getpid()}"
    return row


def _lost_row(task: dict, error: str, status: str = "failed") -> dict:
    return {"name": task["name"], "status": status, "seconds": 0.0, "regions": None, "mapped_segments": None,
            "error": error}


# ---------------------------------------------------------------------------
# backends: each yields rows as jobs finish

@contextlib.contextmanager
def process_pool(workers: int | None = None, threads: int | None = None):
    """A local pool of ``workers`` processes started by spawn, each with ``threads`` threads; for ``run_batch(pool=)``.

    ``threads`` defaults to cores // workers (at least 1). On a clean exit
    the pool is shut down; on an exception or an interrupt its workers are
    terminated (each removes the folder it was building).
    """
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    workers = workers or cores()
    threads = threads or max(1, cores() // workers)
    _start_resource_tracker()
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
                               initializer=_init_worker, initargs=(threads,))
    clean = False
    try:
        yield pool
        clean = True
    finally:
        if clean:
            pool.shutdown(wait=True)
        else:
            _terminate(pool)


def _start_resource_tracker() -> None:
    """Start multiprocessing's resource tracker without its "leaked semaphore" warning.

    A pool stopped by Ctrl-C or SIGTERM can leave a queue lock still
    registered (a worker killed while it held it, a pool being replaced);
    the tracker unlinks it once texfuse has gone, which is its job, but it
    also printed "There appear to be N leaked semaphore objects" on stderr,
    after the one-line message. Only the tracker's own process gets the
    warning filter (its environment at start); the workers do not.
    """
    from multiprocessing import resource_tracker

    old = os.environ.get("PYTHONWARNINGS")
    os.environ["PYTHONWARNINGS"] = ",".join(filter(None, [old, "ignore:resource_tracker:UserWarning"]))
    try:
        resource_tracker.ensure_running()
    finally:
        if old is None:
            del os.environ["PYTHONWARNINGS"]
        else:
            os.environ["PYTHONWARNINGS"] = old


def _terminate(pool, timeout: float = 30.0) -> None:
    """Stop a pool's workers: SIGTERM (each removes its staged folder), then SIGKILL after ``timeout``."""
    processes = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in processes:
        with contextlib.suppress(OSError, ValueError, AttributeError):
            p.terminate()
    deadline = time.monotonic() + timeout
    for p in processes:
        with contextlib.suppress(OSError, ValueError, AttributeError, AssertionError):
            p.join(max(0.0, deadline - time.monotonic()))
            if p.is_alive():
                p.kill()
                p.join(5.0)
    pool.shutdown(wait=True)  # the manager thread ends and the pool's queues and locks are released


def _pool_rows(tasks, workers: int, threads: int, pool=None):
    """Rows of ``tasks`` run on a local process pool, at most ``workers`` at once.

    A worker that dies (killed, out of memory) breaks the pool; the jobs that
    were running are then run again one at a time in a pool of their own, so
    that only a job that kills its worker alone is failed. On a ``pool``
    given by the caller, they are failed at once.
    """
    from concurrent.futures import FIRST_COMPLETED, wait
    from concurrent.futures.process import BrokenProcessPool

    died = "the worker process died while running this job (killed by a signal, or out of memory)"
    queue = collections.deque(tasks)
    while queue:
        suspects = []
        with contextlib.nullcontext(pool) if pool is not None else process_pool(workers, threads) as executor:
            inflight = {}
            while queue or inflight:
                while queue and len(inflight) < workers:
                    task = queue.popleft()
                    inflight[executor.submit(run_one, task)] = task
                done, _ = wait(inflight, return_when=FIRST_COMPLETED)
                if any(isinstance(f.exception(), BrokenProcessPool) for f in done):
                    wait(inflight)  # the pool is broken: every job in it ends now
                    done = list(inflight)
                for future in done:
                    task = inflight.pop(future)
                    if isinstance(future.exception(), BrokenProcessPool):
                        suspects.append(task)
                    else:
                        yield future.result()
                if suspects:
                    break
        if pool is not None:
            for task in [*suspects, *queue]:
                yield _lost_row(task, died)
            return
        while suspects:  # one at a time, in one worker while none dies
            with process_pool(1, threads) as alone:
                while suspects:
                    task = suspects.pop(0)
                    try:
                        yield alone.submit(run_one, task).result()
                    except BrokenProcessPool:
                        yield _lost_row(task, died)
                        break


def _import_distributed():
    try:
        import distributed
    except ImportError:
        raise TexfuseError('--scheduler needs dask.distributed, which is not installed: '
                           'pip install "texfuse[dask]"') from None
    return distributed


def parse_scheduler(address: str) -> tuple[str, int | None]:
    """``("local", N)`` for ``local:N`` (``local``: the number of cores), else ``(address, None)``."""
    text = str(address).strip()
    if text == "local" or text.startswith("local:"):
        count = text[6:] if text != "local" else str(cores())
        if not count.isdigit() or int(count) < 1:
            raise TexfuseError(f"--scheduler '{address}': local:N needs a number of workers N >= 1")
        return "local", int(count)
    if not text:
        raise TexfuseError("--scheduler needs an address (tcp://HOST:PORT) or local:N")
    return text, None


@contextlib.contextmanager
def dask_client(scheduler: str, threads: int | None = None):
    """A dask.distributed Client: a LocalCluster on 127.0.0.1 for ``local:N``, else the scheduler at the address.

    A LocalCluster has N worker processes (started by spawn) of one thread
    each, with ``NUMBA_NUM_THREADS`` = ``threads`` (default cores // N, at
    least 1, as ``process_pool``), no dashboard and no statistical profiler;
    it is closed on exit. ``threads`` is not used for a running scheduler
    (its workers are started by whoever runs them).
    """
    import logging

    distributed = _import_distributed()
    import dask

    address, n = parse_scheduler(scheduler)
    if address == "local":
        threads = threads or max(1, cores() // n)
        saved = dict(os.environ)  # the nanny puts its pre-spawn variables into this process's environment
        # Dask's default MALLOC_TRIM_THRESHOLD_=65536 makes a texfuse job about 1.5 x slower (bench/batch.py):
        # the workers keep glibc's default, as the local pool's do
        with dask.config.set({"distributed.worker.multiprocessing-method": "spawn",
                              "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,
                              # no dashboard reads them: the statistical profiler (it samples every thread's
                              # stack every 10 ms, 7 % of a job's CPU time) is off, and the event-loop and
                              # system monitors tick less often
                              "distributed.worker.profile.enabled": False,
                              "distributed.admin.tick.interval": "500ms",
                              "distributed.admin.system-monitor.interval": "2s"}):
            try:
                if "MALLOC_TRIM_THRESHOLD_" not in _USER_ENVIRON:
                    os.environ.pop("MALLOC_TRIM_THRESHOLD_", None)
                cluster = distributed.LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                                                   dashboard_address=None, silence_logs=logging.ERROR,
                                                   # no dashboard; its HTTP server (health checks): a free
                                                   # port on the loopback
                                                   scheduler_kwargs={"dashboard": False,
                                                                     "dashboard_address": "127.0.0.1:0"},
                                                   env=_thread_environment(threads))
            finally:
                os.environ.clear()
                os.environ.update(saved)
        try:
            with distributed.Client(cluster) as client:
                yield client
        finally:
            cluster.close()
        return
    try:  # the connect timeout is Dask's (distributed.comm.timeouts.connect)
        client = distributed.Client(address)
    except (OSError, TimeoutError, ValueError) as exc:
        raise TexfuseError(f"--scheduler '{address}': cannot reach the Dask scheduler ({exc})") from None
    with client:
        yield client


def _dask_threads(client) -> int:
    try:
        return max(1, sum(w.get("nthreads", 1) for w in client.scheduler_info()["workers"].values()))
    except Exception:  # noqa: BLE001 - only for the progress display
        return 1


def _dask_rows(tasks, client):
    """Rows of ``tasks`` run on a dask.distributed cluster (one task per job; jobs travel as paths)."""
    import uuid

    distributed = _import_distributed()
    run_id = uuid.uuid4().hex[:8]
    futures = {client.submit(run_one, task, key=f"texfuse-batch-{run_id}-{k}", pure=False): task
               for k, task in enumerate(tasks)}
    try:
        for future in distributed.as_completed(list(futures)):
            task = futures[future]
            try:
                yield future.result()
            except Exception as exc:  # noqa: BLE001 - KilledWorker, a lost connection: the job failed
                name = type(exc).__name__
                why = ("the worker process died while running this job (killed, or out of memory)"
                       if name == "KilledWorker" else f"Dask: {name}: {exc}")
                yield _lost_row(task, " ".join(why.split()))
    finally:
        pending = [f for f in futures if not f.done()]
        if pending:
            with contextlib.suppress(Exception):
                client.cancel(pending)


# ---------------------------------------------------------------------------
# the batch

@dataclass
class BatchResult:
    """What ``run_batch`` did: one row per job (manifest order), the wall time, and whether it was interrupted."""

    output: Path
    rows: list
    seconds: float
    interrupted: bool = False

    @property
    def counts(self) -> dict:
        c = collections.Counter(r["status"] for r in self.rows)
        return {s: int(c.get(s, 0)) for s in STATUSES}

    @property
    def exit_status(self) -> int:
        """0: every job done or skipped; 1: some failed (or were interrupted)."""
        return 0 if all(r["status"] in ("done", "skipped") for r in self.rows) else 1


def _write_rows(out: Path, rows: list, info: dict) -> None:
    from ._io import save_text

    text = io.StringIO()
    writer = csv.writer(text, lineterminator="\n")
    writer.writerow(CSV_COLUMNS)
    for r in rows:
        writer.writerow(["" if r.get(c) is None else r.get(c) for c in CSV_COLUMNS])
    save_text(out / "batch.csv", text.getvalue(), "batch.csv")
    c = collections.Counter(r["status"] for r in rows)
    save_text(out / "batch.json", json.dumps(dict(info, counts={s: int(c.get(s, 0)) for s in STATUSES},
                                                  jobs=rows), indent=1) + "\n", "batch.json")


@contextlib.contextmanager
def _lock(out: Path):
    """Hold OUT/.texfuse-batch/lock: a second batch into the same folder fails at once."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        yield
        return
    path = out / RECORDS / "lock"
    f = open(path, "a+")
    try:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise TexfuseError(f"output folder '{out}' is in use by another texfuse batch") from None
        yield
    finally:
        f.close()


def check_batch_output(out, jobs, protect=()) -> Path:
    """Refuse an OUT that cannot hold the batch: a file, a missing parent, batch.csv/.json a folder or an input."""
    from ._io import check_output_path
    from .outputs import refuse_overwriting_inputs

    out = Path(out)
    if out.exists() and not out.is_dir():
        raise TexfuseError(f"output folder '{out}' is a file")
    parent = out.parent if str(out.parent) else Path(".")
    if not out.exists() and not parent.is_dir():
        raise TexfuseError(f"output folder '{out}': its parent '{parent}' does not exist")
    inputs = [*protect, *(p for bj in jobs for p in (*bj.job.images, *mesh_files(bj.job)))]
    for name in RESERVED:
        refuse_overwriting_inputs(out / name, inputs, name)
        if out.is_dir():
            check_output_path(out / name, name)
    # jobs run in any order and replace their folders: no input may be inside one
    folders = {(out / bj.name).resolve(): bj.name for bj in jobs}
    for bj in jobs:
        for key, p in [*(("images", p) for p in bj.job.images), *(("mesh", p) for p in mesh_files(bj.job)),
                       *(("manifest", p) for p in protect)]:
            if p is None:
                continue
            inside = next((folders[a] for a in Path(p).resolve().parents if a in folders), None)
            if inside is not None:
                what = f"{bj.where}: key '{key}': '{p}'" if key != "manifest" else f"manifest '{p}'"
                raise TexfuseError(f"{what} is inside the output folder of job '{inside}' ({out / inside}), "
                                   "which the batch replaces; move it or rename the job")
    return out


def run_batch(jobs, out, *, workers: int | None = None, scheduler: str | None = None, client=None,
              pool=None, force: bool = False, protect=(), progress=None, info=None) -> BatchResult:
    """Run every job of a manifest into ``out``: skip the finished ones, run the rest, write batch.csv/.json.

    Parameters
    ----------
    jobs : list of BatchJob
        From :func:`read_manifest`.
    out : str or Path
        The batch folder: job NAME writes ``out/NAME/``. Made if missing.
    workers : int, optional
        Local worker processes (default: the cores, at most one per job).
    scheduler : str, optional
        A dask.distributed scheduler address, or ``local:N`` for a
        LocalCluster of N processes on 127.0.0.1 for this run.
    client : distributed.Client, optional
        Run on this client's cluster instead (``scheduler`` is then ignored).
    pool : ProcessPoolExecutor, optional
        Run on this pool (:func:`process_pool`) instead of starting one;
        several batches can share its workers.
    force : bool
        Redo finished jobs too.
    protect : sequence of paths
        Files no job folder may hold (the manifest).
    progress : callable, optional
        ``progress(counts, row)``, called before the first job (``row`` None)
        and after each; ``counts`` has ``total``, ``done``, ``failed``,
        ``skipped``, ``running`` and ``eta`` (seconds, or None).
    info : dict, optional
        Extra keys for batch.json (the manifest's path).

    Returns
    -------
    BatchResult
        Rows in manifest order. Interrupted (Ctrl-C, SIGTERM), the rows so
        far are written and KeyboardInterrupt propagates.
    """
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise TexfuseError(f"`workers` must be an integer >= 1, got {workers!r}")
    if not str(out).strip():  # Path("") is the current folder: an unset variable, not a choice
        raise TexfuseError("the output folder is an empty name (give the batch folder; '.' is the current one)")
    out = check_batch_output(Path(out).absolute(), jobs, protect)
    t_start = time.perf_counter()
    with contextlib.ExitStack() as stack:
        if client is None and scheduler is not None:  # connect (or start the cluster) before writing anything
            parse_scheduler(scheduler)
            client = stack.enter_context(dask_client(scheduler))
        out.mkdir(exist_ok=True)
        (out / RECORDS).mkdir(exist_ok=True)
        stack.enter_context(_lock(out))
        return _run_locked(jobs, out, workers, scheduler, client, pool, force, protect, progress, info,
                           t_start)


def _run_locked(jobs, out, workers, scheduler, client, pool, force, protect, progress, info, t_start) -> BatchResult:
    """``run_batch`` once OUT exists and is locked."""
    from .outputs import remove_leftovers

    remove_leftovers(out)
    planned = plan_batch(jobs, out, force)
    rows = {p.job.name: p.row for p in planned if p.action == "skip"}
    tasks = [{"name": p.job.name, "record": str(_record_path(out, p.job.name)), "protect": [str(x) for x in protect],
              "job": dataclasses.replace(p.job.job, output=str(out / p.job.name), overwrite=p.action == "redo")}
             for p in planned if p.action != "skip"]
    order = [bj.name for bj in jobs]
    meta = dict(info or {}, texfuse=_version(), output=str(out),
                backend=f"dask {scheduler or 'client'}" if client is not None else "local processes",
                started=time.strftime("%Y-%m-%dT%H:%M:%S%z"))
    state = {"running": 0, "finished": 0, "t_exec": None, "written": 0.0}

    def counts():
        c = collections.Counter(r["status"] for r in rows.values())
        eta = None
        if state["finished"] and state["t_exec"] is not None:
            eta = (time.perf_counter() - state["t_exec"]) / state["finished"] * (len(tasks) - state["finished"])
        return {"total": len(order), "done": c["done"], "failed": c["failed"], "skipped": c["skipped"],
                "running": state["running"], "eta": eta}

    def all_rows():
        return [rows.get(name) or _lost_row({"name": name}, "interrupted before it finished", "interrupted")
                for name in order]

    def write(final=False):
        meta["seconds"] = round(time.perf_counter() - t_start, 3)
        _write_rows(out, all_rows() if final else [rows[n] for n in order if n in rows], meta)
        state["written"] = time.perf_counter()

    if progress:
        progress(counts(), None)
    try:
        if tasks:
            state["t_exec"] = time.perf_counter()
            with _backend_rows(tasks, workers, client, pool) as (stream, slots):
                state["running"] = min(slots, len(tasks))
                if progress:
                    progress(counts(), None)
                for row in stream:
                    rows[row["name"]] = row
                    state["finished"] += 1
                    state["running"] = min(slots, len(tasks) - state["finished"])
                    if progress:
                        progress(counts(), row)
                    if time.perf_counter() - state["written"] > WRITE_INTERVAL:
                        write()
    except KeyboardInterrupt:
        remove_leftovers(out)  # the staged folders of workers killed outright
        state["running"] = 0
        write(final=True)
        if progress:
            progress(counts(), None)
        raise
    remove_leftovers(out)
    write(final=True)
    return BatchResult(output=out, rows=all_rows(), seconds=time.perf_counter() - t_start)


@contextlib.contextmanager
def _backend_rows(tasks, workers, client, pool):
    """(row iterator, parallel slots) of the backend: the Dask client's cluster, else a local process pool."""
    if client is not None:
        stream, slots = _dask_rows(tasks, client), _dask_threads(client)
    elif pool is not None:
        slots = pool._max_workers
        stream = _pool_rows(tasks, slots, 0, pool)
    else:
        n = min(workers or cores(), len(tasks))
        stream, slots = _pool_rows(tasks, n, max(1, cores() // n)), n
    with contextlib.closing(stream):  # closing a generator stops what it started (its finally blocks)
        yield stream, slots


def _version() -> str:
    from . import __version__

    return __version__
