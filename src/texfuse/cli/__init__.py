"""The ``texfuse`` command line: ``main(argv) -> int``, one module per subcommand.

Each subcommand module has a docstring (its help), ``add_arguments(parser)`` and
``run(args) -> int``; it only parses arguments and calls the public API.
Every fault is one line on stderr and exit status 2, never a traceback: bad
input (``TexfuseError``), a usage error (with "see `texfuse CMD --help`"), a
file system error (disk full, read-only, name too long) or too little
memory. Ctrl-C, SIGTERM and SIGHUP remove what was being written and exit
with 128 + the signal number (130 for Ctrl-C).
"""

from __future__ import annotations

import argparse
import contextlib
import errno
import importlib
import importlib.util
import logging
import os
import signal
import sys

from .. import __version__
from ..errors import TexfuseError

#: subcommands in the order ``--help`` lists them
SUBCOMMANDS = ("run", "demo", "fuse", "map", "render", "metrics", "batch")


class UsageError(Exception):
    """A command line argparse cannot parse; ``main`` prints it as one line."""

    def __init__(self, message: str, prog: str):
        super().__init__(message)
        self.prog = prog


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors (no 20-line usage)."""

    def error(self, message):
        raise UsageError(message, self.prog)


class Interrupted(KeyboardInterrupt):
    """SIGTERM or SIGHUP, handled as Ctrl-C is: what was being written is removed."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


def _subcommand_modules():
    for name in SUBCOMMANDS:
        modname = f"{__name__}.{name}"
        if importlib.util.find_spec(modname) is not None:
            yield name, importlib.import_module(modname)


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="texfuse",
                    description="Fuse texture images, map them onto a mesh and render it under lights, on the CPU.")
    parser.add_argument("--version", action="version", version=f"texfuse {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    sub.required = True
    for name, module in _subcommand_modules():
        doc = (module.__doc__ or "").strip()
        p = sub.add_parser(name, help=doc.splitlines()[0] if doc else None, description=doc,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
        p.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors")
        module.add_arguments(p)
        p.set_defaults(_run=module.run, _parser=p)
    return parser


@contextlib.contextmanager
def _logging_to_stderr(quiet: bool):
    """Send the package's log to stderr while the command runs; restore it after."""
    logger = logging.getLogger("texfuse")
    saved = (logger.level, logger.propagate)
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("texfuse: %(message)s"))
    logger.addHandler(handler)
    logger.setLevel(logging.WARNING if quiet else logging.INFO)
    logger.propagate = False
    try:
        yield
    finally:
        logger.removeHandler(handler)
        logger.setLevel(saved[0])
        logger.propagate = saved[1]


@contextlib.contextmanager
def _signals_as_interrupts():
    """SIGTERM and SIGHUP raise :class:`Interrupted` in the main thread while the command runs."""
    def handler(signum, frame):
        raise Interrupted(signum)

    saved = {}
    if threading_is_main():
        for sig in (signal.SIGTERM, getattr(signal, "SIGHUP", None)):
            if sig is not None:
                saved[sig] = signal.signal(sig, handler)
    try:
        yield
    finally:
        for sig, old in saved.items():
            signal.signal(sig, old)


def threading_is_main() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


def _os_error(exc: OSError) -> str:
    """One line for a file system error, naming the file."""
    where = f"'{exc.filename}': " if getattr(exc, "filename", None) else ""
    reason = {errno.ENOSPC: "no space left on the device", errno.EROFS: "the file system is read-only",
              errno.EACCES: "permission denied", errno.ENAMETOOLONG: "the file name is too long",
              errno.EBUSY: "the file or folder is busy (in use)", errno.EDQUOT: "the disk quota is exceeded",
              }.get(exc.errno, exc.strerror or str(exc))
    return f"{where}{reason}"


def emit_json(data, written: bool = True) -> None:
    """Write ``data`` as JSON on stdout; a TexfuseError when stdout is closed or full (a broken pipe is main's).

    ``written``: the command wrote its results to files too, and the error says so.
    """
    if sys.stdout is None:
        raise TexfuseError("--json: standard output is closed" + (" (the results are written; drop --json)"
                                                                  if written else ""))
    from ..report import report_json

    try:
        sys.stdout.write(report_json(data))  # as report.json: NaN and inf as null, NumPy values as numbers
        sys.stdout.flush()
    except BrokenPipeError:  # the reader has gone (| head): quiet, as for any other output (see main)
        raise
    except (OSError, ValueError) as exc:
        with contextlib.suppress(OSError, ValueError):
            sys.stdout = open(os.devnull, "w")  # nothing more to write there, even at exit
        why = _os_error(exc) if isinstance(exc, OSError) else "it is closed"
        raise TexfuseError(f"--json: cannot write to standard output ({why})"
                           + ("; the results are written" if written else "")) from None


def _error(prefix: str, message: str) -> int:
    message = message.replace("\r", "\\r").replace("\n", "\\n")  # a file name holding a newline: still one line
    with contextlib.suppress(OSError, ValueError, AttributeError):
        print(f"{prefix}: error: {message}", file=sys.stderr)
    return 2


def _usage(exc: UsageError, argv) -> int:
    """A usage error: one line naming the command, and where its help is."""
    command = exc.prog.split(" ", 1)[1] if " " in exc.prog else ""
    if not command:  # the top-level parser (unrecognized arguments): name the subcommand given
        command = next((a for a in argv if a in SUBCOMMANDS), "")
    prog = f"texfuse {command}".strip()
    return _error("texfuse", f"{command + ': ' if command else ''}{exc} (see `{prog} --help`)")


def main(argv=None) -> int:
    """Run the command line; return the exit status (0 ok, 2 bad input, 130 interrupted)."""
    prog = "texfuse"
    try:
        with _signals_as_interrupts():
            parser = build_parser()
            try:
                args = parser.parse_args(argv)
            except UsageError as exc:
                return _usage(exc, sys.argv[1:] if argv is None else argv)
            except SystemExit as exc:  # --help, --version
                return int(exc.code or 0)
            with _logging_to_stderr(getattr(args, "quiet", False)):
                return int(args._run(args) or 0)
    except TexfuseError as exc:
        return _error(prog, str(exc))
    except UsageError as exc:
        return _usage(exc, sys.argv[1:] if argv is None else argv)
    except BrokenPipeError:  # stdout closed early (e.g. piped into head)
        with contextlib.suppress(OSError, ValueError):
            sys.stdout = open(os.devnull, "w")
        return 0
    except OSError as exc:
        return _error(prog, _os_error(exc))
    except MemoryError:
        return _error(prog, "not enough memory for this job (try smaller images or fewer faces)")
    except KeyboardInterrupt as exc:
        signum = getattr(exc, "signum", signal.SIGINT)
        with contextlib.suppress(OSError, ValueError, AttributeError):
            print(f"{prog}: interrupted; no partial output was left", file=sys.stderr)
        return 128 + int(signum)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
