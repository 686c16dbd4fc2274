"""The one thread pool texfuse's nogil kernels run on.

Kernels compiled with ``nogil=True`` release the GIL, so plain Python threads
run them in parallel without numba's ``parallel=True`` (whose compile time
is several times longer). The pool is made on first use with
``numba.get_num_threads()`` workers (``NUMBA_NUM_THREADS``) and is forgotten
in a child made by ``fork``: the child makes its own on first use instead of
waiting for the parent's threads, which do not exist there.
"""

from __future__ import annotations

import os
import threading
from concurrent.futures import ThreadPoolExecutor, wait

_POOL = None  # (thread count, ThreadPoolExecutor), made on first use
_LOCK = threading.Lock()


def _forget_pool_in_child() -> None:
    global _POOL, _LOCK
    _POOL = None
    _LOCK = threading.Lock()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_forget_pool_in_child)


def thread_count() -> int:
    """The number of threads kernels run on: ``numba.get_num_threads()``."""
    import numba

    return int(numba.get_num_threads())


def pool(threads: int | None = None) -> ThreadPoolExecutor:
    """The shared pool, with ``threads`` (default ``thread_count()``) workers (remade when that count changes)."""
    global _POOL
    threads = thread_count() if threads is None else threads
    with _LOCK:
        if _POOL is None or _POOL[0] != threads:
            if _POOL is not None:
                _POOL[1].shutdown(wait=False)
            _POOL = (threads, ThreadPoolExecutor(max_workers=threads, thread_name_prefix="texfuse"))
        return _POOL[1]


def map_tasks(function, items) -> list:
    """``[function(item) for item in items]``, run on the shared pool; the results in order.

    Every task has finished when this returns or raises (the first task's
    exception, in order; on an interrupt, the tasks not yet started are
    dropped), so a caller that cleans up after an error never races a task
    still writing.
    """
    items = list(items)
    threads = thread_count()  # once: numba.get_num_threads() takes 20-25 us (2 ms of a 33 ms render, per task)
    if threads == 1 or len(items) <= 1:
        return [function(item) for item in items]
    executor = pool(threads)
    futures = [executor.submit(function, item) for item in items]
    try:
        wait(futures)
    except BaseException:  # Ctrl-C while waiting: drop what has not started, let the running tasks end
        for future in futures:
            future.cancel()
        wait(futures)
        raise
    return [future.result() for future in futures]


def in_parallel(kernel, n, *args, tasks_per_thread=8, min_chunk=1) -> None:
    """Run ``kernel(lo, hi, *args)`` over ``range(n)`` in chunks on the shared pool.

    The kernels release the GIL (``nogil=True``) and write disjoint parts of
    their outputs; chunks are handed out as threads become free.
    """
    threads = thread_count()
    chunk = max(min_chunk, -(-n // (threads * tasks_per_thread)))
    bounds = [(lo, min(n, lo + chunk)) for lo in range(0, n, chunk)]
    map_tasks(lambda b: kernel(b[0], b[1], *args), bounds)
