"""The README's option tables, made from the parameter dataclasses (``texfuse.params``).

The README holds each table between ``<!-- options: SECTION -->`` and
``<!-- /options -->``; ``tests/test_readme.py`` checks that they are what
:func:`option_table` makes, and ``python -m texfuse.cli._docs README.md``
rewrites them.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

from ..params import STAGES, fields_of

_BLOCK = re.compile(r"(<!-- options: (\w+) -->\n)(.*?)(<!-- /options -->)", re.S)

#: defaults that differ by subcommand, as the tables say them
_DEFAULTS = {("render", "size"): "768x768 (`run`), 1024x1024 (`render`), 512x512 (the library)"}


def option_table(section: str) -> str:
    """The markdown table of one stage's options: option, default, meaning."""
    rows = ["| option | default | meaning |", "| --- | --- | --- |"]
    for f in fields_of(STAGES[section]):
        spec = f.metadata["spec"]
        if not spec.cli:
            continue
        metavar = f" {spec.metavar}" if spec.metavar and spec.kind != "bool" else ""
        default = _DEFAULTS.get((section, f.name), spec.default_text(f.default))
        if f.default is not None and spec.kind in ("choice", "scale") and not default.startswith("`"):
            default = f"`{default}`"
        rows.append(f"| `{spec.option(f.name)}{metavar}` | {default} | {spec.help} |")
    return "\n".join(rows) + "\n"


def update(text: str) -> str:
    """``text`` (the README) with every generated table made anew."""
    return _BLOCK.sub(lambda m: m.group(1) + option_table(m.group(2)) + m.group(4), text)


def blocks(text: str) -> dict:
    """section -> the table the README holds for it."""
    return {m.group(2): m.group(3) for m in _BLOCK.finditer(text)}


if __name__ == "__main__":  # pragma: no cover
    path = Path(sys.argv[1] if len(sys.argv) > 1 else "README.md")
    path.write_text(update(path.read_text()))
