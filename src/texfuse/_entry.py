"""The ``texfuse`` command's entry point: as little as possible before ``main`` can catch Ctrl-C.

It imports the CLI inside a ``try``, so an interrupt during start-up is one
line too, and it leaves without the interpreter's slow teardown once every
file is written and the streams are flushed.
"""

import os
import sys


def main() -> None:
    try:
        from .cli import main as cli_main

        code = cli_main()
    except KeyboardInterrupt:
        sys.stderr.write("texfuse: interrupted; no partial output was left\n")
        code = 130
    for stream in (sys.stdout, sys.stderr):
        try:
            if stream is not None:
                stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(code)
