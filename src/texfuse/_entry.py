"""The ``texfuse`` command's entry point: as little as possible before ``main`` can catch Ctrl-C.

It imports the CLI inside a ``try``, so an interrupt during start-up is one
line too, and it leaves without the interpreter's slow teardown once every
file is written and the streams are flushed. For the commands that compile
ahead on a first run (``demo``, ``run``, ``map``) it starts the compile-ahead
process first of all, so that process's imports overlap this one's
(``texfuse._ahead.start_early``).
"""

import os
import sys


#: the subcommands that compile ahead on a first run (``compile_ahead=True``)
COMPILE_AHEAD = ("demo", "run", "map")


def main() -> None:
    from . import _ahead

    try:
        if _compiles_ahead(sys.argv[1:]):
            _ahead.start_early()
        from .cli import main as cli_main

        code = cli_main()
    except KeyboardInterrupt:
        sys.stderr.write("texfuse: interrupted; no partial output was left\n")
        code = 130
    finally:
        _ahead.stop_early()  # a helper the run never gave a job (a usage error, a warm cache)
    _release_semaphores()
    for stream in (sys.stdout, sys.stderr):
        try:
            if stream is not None:
                stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(code)


def _compiles_ahead(argv) -> bool:
    """Whether the command line ``argv`` is a run of a subcommand that compiles ahead (not its --help)."""
    return bool(argv) and argv[0] in COMPILE_AHEAD and not {"-h", "--help"} & set(argv)


def _release_semaphores() -> None:
    """Unlink the named semaphores of a process pool (``batch``) as interpreter exit would.

    ``os._exit`` skips multiprocessing's exit finalizers. After an interrupted
    batch the pool's queue locks were then still registered, and
    multiprocessing's resource tracker printed "There appear to be N leaked
    semaphore objects" on stderr once texfuse had gone: a second line after
    the one-line message. ``_run_finalizers(0)`` is what multiprocessing's
    own exit function runs first.
    """
    util = sys.modules.get("multiprocessing.util")
    if util is not None:
        try:
            util._run_finalizers(0)
        except Exception:  # noqa: BLE001 - leaving anyway: never let the cleanup change the exit status
            pass
