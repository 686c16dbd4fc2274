"""TOML config files for ``texfuse run``: the same options as the command line.

A key is an option's name with ``_`` or ``-`` (``min_region`` for
``--min-region``), at the top level or in the section of its option group
(``[fusion]``, ``[mapping]``, ``[render]``, ``[mesh]``). Options given on the
command line override the file. Unknown keys and values of the wrong type are
refused with the key named.
"""

from __future__ import annotations

import argparse
import tomllib
from pathlib import Path

from ..errors import TexfuseError

_SKIP = {"help", "quiet", "config", "version"}


def _schema(parser: argparse.ArgumentParser) -> dict:
    """dest -> (action, section) for every option a config may set."""
    out = {}
    for group in parser._action_groups:
        section = group.title if group.title not in ("positional arguments", "options", "optional arguments") else None
        for action in group._group_actions:
            if action.dest in _SKIP or action.dest.startswith("_") or action.dest == argparse.SUPPRESS:
                continue
            out[action.dest] = (action, section)
    return out


def _convert(key: str, value, action: argparse.Action, where: str):
    def bad(expected):
        return TexfuseError(f"config '{where}': key '{key}' must be {expected}, got {value!r}")

    def scalar(v):
        kind = action.type
        if kind is int:
            if isinstance(v, bool) or not isinstance(v, int):
                raise bad("an integer")
        elif kind is float:
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise bad("a number")
            v = float(v)
        else:
            if not isinstance(v, str):
                raise bad("a string")
            if kind is not None:
                v = kind(v)
        if action.choices is not None and v not in action.choices:
            raise bad("one of " + ", ".join(map(str, action.choices)))
        return v

    if action.nargs == 0:  # store_true / store_false
        if not isinstance(value, bool):
            raise bad("true or false")
        return value
    if isinstance(action, argparse._AppendAction) or action.nargs in ("+", "*") or isinstance(action.nargs, int):
        if not isinstance(value, list):
            raise bad("a list")
        if isinstance(action.nargs, int) and len(value) != action.nargs:
            raise bad(f"a list of {action.nargs} values")
        if action.nargs == "+" and not value:
            raise bad("a non-empty list")
        return [scalar(v) for v in value]
    return scalar(value)


def apply_config(parser: argparse.ArgumentParser, path) -> dict:
    """Read the TOML file at ``path`` and make its values the parser's defaults; return them."""
    path = Path(path)
    try:
        with open(path, "rb") as f:
            data = tomllib.load(f)
    except FileNotFoundError:
        raise TexfuseError(f"config '{path}' does not exist") from None
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise TexfuseError(f"config '{path}' is not valid TOML: {exc}") from None
    schema = _schema(parser)
    sections = {s for _, s in schema.values() if s}
    values = {}

    def take(key, value, section):
        dest = key.replace("-", "_")
        if dest not in schema:
            where = f"[{section}] " if section else ""
            raise TexfuseError(f"config '{path}': unknown key {where}'{key}'")
        action, home = schema[dest]
        if section is not None and section != home:
            raise TexfuseError(f"config '{path}': key '{key}' belongs in [{home}]" if home
                               else f"config '{path}': key '{key}' belongs at the top level")
        values[dest] = _convert(key, value, action, str(path))

    for key, value in data.items():
        if isinstance(value, dict):
            if key not in sections:
                raise TexfuseError(f"config '{path}': unknown section [{key}] (use {', '.join(sorted(sections))})")
            for k, v in value.items():
                take(k, v, key)
        else:
            take(key, value, None)
    parser.set_defaults(**values)
    return values
