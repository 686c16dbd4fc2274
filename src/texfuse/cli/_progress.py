"""A rich-based progress object for the CLI (see ``texfuse.progress``).

Each stage prints one line with its time when it ends; a stage given a total
shows a progress bar while it runs. ``quiet=True`` shows nothing.
"""

from __future__ import annotations

import contextlib
import sys
import time


class _Task:
    def __init__(self, bar, task_id):
        self._bar, self._id = bar, task_id

    def advance(self, n: int = 1) -> None:
        if self._bar is not None:
            self._bar.advance(self._id, n)


class CliProgress:
    """Progress lines on stderr; a bar for stages with a known total."""

    def __init__(self, quiet: bool = False):
        self.quiet = quiet
        self.times: dict[str, float] = {}
        from rich.console import Console

        self.console = Console(file=sys.stderr, highlight=False)

    @contextlib.contextmanager
    def stage(self, name: str, total: int | None = None):
        t0 = time.perf_counter()
        if self.quiet or not self.console.is_terminal:  # no bars or spinners in a log file
            yield _Task(None, None)
        elif total:
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

            with Progress(TextColumn("  {task.description}"), BarColumn(), MofNCompleteColumn(),
                          TimeElapsedColumn(), console=self.console, transient=True) as bar:
                yield _Task(bar, bar.add_task(name, total=total))
        else:
            with self.console.status(f"  {name} ...", spinner="dots"):
                yield _Task(None, None)
        dt = time.perf_counter() - t0
        self.times[name] = self.times.get(name, 0.0) + dt
        if not self.quiet:
            self.console.print(f"  {name:<28} {dt:8.2f} s")
