"""Progress reporting: an object passed in, never printing from the library.

Library functions take ``progress=None``; when given, it is an object with a
``stage(name, total=None)`` method returning a context manager whose value has
``advance(n=1)``. :class:`NullProgress` is the silent default; the CLI passes a
rich-based one (``texfuse.cli._progress``).
"""

from __future__ import annotations

import contextlib
import time


class _NullTask:
    def advance(self, n: int = 1) -> None:
        pass


class NullProgress:
    """Progress that shows nothing."""

    @contextlib.contextmanager
    def stage(self, name: str, total: int | None = None):
        yield _NullTask()


def ensure(progress):
    """Return ``progress`` or a :class:`NullProgress` when it is None."""
    return NullProgress() if progress is None else progress


@contextlib.contextmanager
def timed(progress, timings: dict, name: str, total: int | None = None):
    """A progress stage that also records its wall time in ``timings[name]`` (seconds)."""
    with ensure(progress).stage(name, total) as task:
        t0 = time.perf_counter()
        yield task
        timings[name] = time.perf_counter() - t0
