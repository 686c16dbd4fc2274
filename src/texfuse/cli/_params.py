"""Command-line options made from the parameter dataclasses (``texfuse.params``).

Each field becomes one option: its flag, choices, default and help come from
the field's ``Spec``. Options that are not given stay ``None``, so a config
file's value (or the dataclass default) applies; values that are given are
checked by the same ``Spec`` as in the library, and errors name the option.
"""

from __future__ import annotations

from ..config import RUN_OPTIONS
from ..params import fields_of


def _help(spec, default) -> str:
    text = default if isinstance(default, str) and spec.kind not in ("choice", "scale") else spec.default_text(default)
    return f"{spec.help} (default {text})" if text else spec.help


def add_option(group, name: str, spec, default) -> None:
    """One option for a parameter ``name`` described by ``spec``; ``default`` is shown in the help."""
    flag = spec.option(name)
    metavar = spec.metavar or ("{" + ",".join(spec.choices) + "}" if spec.choices else None)
    kw = dict(dest=name, default=None, help=_help(spec, default))
    if spec.kind == "bool":
        group.add_argument(flag, action="store_true", **kw)
    elif spec.kind == "texts":
        group.add_argument(flag, action="append", metavar=metavar, **kw)
    elif spec.kind in ("floats", "rgb"):
        group.add_argument(flag, nargs="+", metavar=metavar, **kw)
    else:
        group.add_argument(flag, metavar=metavar, **kw)


def add_stage_options(parser, section: str, cls, *, only=None, exclude=(), defaults=None) -> None:
    """The options of one stage's dataclass, in an argument group titled ``section``."""
    group = parser.add_argument_group(section)
    for f in fields_of(cls):
        spec = f.metadata["spec"]
        if not spec.cli or f.name in exclude or (only is not None and f.name not in only):
            continue
        add_option(group, f.name, spec, (defaults or {}).get(f.name, f.default))
    return group


def add_run_option(group, name: str, default=None) -> None:
    """One of the run's own options (``config.RUN_OPTIONS``: light, overwrite, ...)."""
    add_option(group, name, RUN_OPTIONS[name][1], default)


def given_options(args, specs: dict) -> dict:
    """The options given on the command line, checked: {name: canonical value}.

    ``specs`` maps option names (argparse dests) to their Spec; an error
    names the option as it is typed (``--smooth-passes``).
    """
    out = {}
    for name, spec in specs.items():
        value = getattr(args, name, None)
        if value is None or value == []:
            continue
        out[name] = spec.convert(value, spec.option(name))
    return out


def specs_of(*classes, extra=()) -> dict:
    """name -> Spec of every field of ``classes`` and of the run options named in ``extra``."""
    out = {f.name: f.metadata["spec"] for cls in classes for f in fields_of(cls)}
    out.update({name: RUN_OPTIONS[name][1] for name in extra})
    return out
