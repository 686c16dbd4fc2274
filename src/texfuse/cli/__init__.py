"""The ``texfuse`` command line: ``main(argv) -> int``, one module per subcommand.

Each subcommand module has a docstring (its help), ``add_arguments(parser)`` and
``run(args) -> int``; it only parses arguments and calls the public API.
Bad input (``TexfuseError``, unreadable files) is one line on stderr and exit
status 2, never a traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import importlib.util
import logging
import sys

from .. import __version__
from ..errors import TexfuseError

#: subcommands in the order ``--help`` lists them
SUBCOMMANDS = ("run", "demo", "fuse", "map", "render", "metrics", "batch")


def _subcommand_modules():
    for name in SUBCOMMANDS:
        modname = f"{__name__}.{name}"
        if importlib.util.find_spec(modname) is not None:
            yield name, importlib.import_module(modname)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="texfuse",
        description="Fuse texture images, map them onto a mesh and render it under lights, on the CPU.",
    )
    parser.add_argument("--version", action="version", version=f"texfuse {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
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


def main(argv=None) -> int:
    """Run the command line; return the exit status (0 ok, 2 bad input, 130 interrupted)."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        if getattr(args, "config", None) is not None:
            # the file's values become the subcommand's defaults; the command line overrides them
            from ._config import apply_config

            apply_config(args._parser, args.config)
            args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse: --help (0) or a usage error (2)
        return int(exc.code or 0)
    except TexfuseError as exc:
        print(f"texfuse: error: {exc}", file=sys.stderr)
        return 2
    try:
        with _logging_to_stderr(getattr(args, "quiet", False)):
            return int(args._run(args) or 0)
    except TexfuseError as exc:
        print(f"texfuse: error: {exc}", file=sys.stderr)
        return 2
    except (FileNotFoundError, IsADirectoryError, PermissionError, NotADirectoryError) as exc:
        target = f" '{exc.filename}'" if getattr(exc, "filename", None) else ""
        print(f"texfuse: error:{target} {exc.strerror or exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # stdout closed early (e.g. piped into head)
        sys.stderr.close()
        return 0
    except KeyboardInterrupt:
        print("texfuse: interrupted; no partial output was left", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
