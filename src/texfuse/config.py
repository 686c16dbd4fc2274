"""The options of a run, from a TOML file or a table of one (``run --config``, ``batch`` manifests).

A key is an option's name with ``_`` or ``-`` (``min_region`` for
``--min-region``), at the top level or in the section of its stage:
``[mesh]``, ``[fusion]``, ``[mapping]``, ``[render]`` (one per dataclass of
``texfuse.params``, plus ``light`` in ``[render]``). The run's own keys
(``images``, ``output``, ``overwrite``) are at the top level. Paths are
relative to the folder of the file. Unknown keys, keys in the wrong
section and values of the wrong type are refused, naming the key.

:func:`read_toml` reads a file, :func:`options_from_table` checks one table
(the keys of one job), and :func:`job_from_options` turns checked options
(from a file, the command line or both) into a :class:`Job`.
"""

from __future__ import annotations

import dataclasses
import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from .errors import TexfuseError
from .params import STAGES, FusionParams, MappingParams, MeshParams, RenderParams, Spec, fields_of

#: the default lights of a run: key light from the upper left front, fill light from the right
DEFAULT_LIGHTS = ("dir:-1,-1,-1", "point:3,1,3:intensity=0.8")
#: the render size of a run (``render`` alone defaults to 512 x 512)
RUN_SIZE = (768, 768)
#: a config file larger than this is refused unread
MAX_CONFIG_BYTES = 1 << 20

#: options of a run besides the stage dataclasses: key -> (section or None, Spec)
RUN_OPTIONS = {
    "images": (None, Spec("texts", "texture images of one surface (PNG, JPEG, TIFF, BMP), all the same size",
                          metavar="IMAGE")),
    "output": (None, Spec("text", "the output folder", metavar="DIR")),
    "overwrite": (None, Spec("bool", "replace an existing output folder that texfuse wrote")),
    "light": ("render", Spec("texts", "a light, repeatable: dir:X,Y,Z or point:X,Y,Z, optional :color=R,G,B "
                                      ":intensity=I", metavar="SPEC")),
}
#: keys whose values are paths (relative to the config file's folder)
PATH_KEYS = {"images", "output", "mesh"}


def schema() -> dict:
    """key -> (section or None, Spec, params class or None) for every key a config may set."""
    out = {key: (section, spec, None) for key, (section, spec) in RUN_OPTIONS.items()}
    for section, cls in STAGES.items():
        for f in fields_of(cls):
            out[f.name] = (section, f.metadata["spec"], cls)
    return out


def read_toml(path, what: str = "config", max_bytes: int = MAX_CONFIG_BYTES) -> dict:
    """The parsed TOML file at ``path``; a TexfuseError naming it (as ``what``) when it cannot be read.

    A file larger than ``max_bytes``, or one that is not a regular file (``/dev/zero``), is refused unread.
    """
    path = Path(path)
    label = f"{what} '{path}'"
    try:
        if not path.is_file():
            raise TexfuseError(f"{label} " + ("does not exist" if not path.exists() else "is not a regular file"))
        if path.stat().st_size > max_bytes:
            raise TexfuseError(f"{label} is larger than {max_bytes} bytes; is it a {what}?")
        with open(path, "rb") as f:
            data = f.read(max_bytes + 1)
        return tomllib.loads(data.decode("utf-8-sig"))  # -sig: a byte order mark, as Windows editors write
    except TexfuseError:
        raise
    except UnicodeDecodeError:
        raise TexfuseError(f"{label} is not UTF-8 text") from None
    except tomllib.TOMLDecodeError as exc:
        raise TexfuseError(f"{label} is not valid TOML: {exc}") from None
    except OSError as exc:
        raise TexfuseError(f"{label} could not be read: {exc.strerror or exc}") from None


def _resolve(value, base: Path):
    """Paths relative to ``base`` (absolute ones unchanged)."""
    if isinstance(value, tuple):
        return tuple(_resolve(v, base) for v in value)
    if value is None:
        return None
    p = Path(os.path.expanduser(str(value)))
    return str(p if p.is_absolute() else base / p)


def options_from_table(table: dict, where: str, base: Path | None = None, allowed=None) -> dict:
    """Check the keys and values of one config table; return {key: value} in canonical form.

    Parameters
    ----------
    table : dict
        A parsed TOML table: keys at the top level, or in their sections.
    where : str
        How errors name the table ("config 'run.toml'", "manifest 'm.toml' job 'a'").
    base : Path, optional
        Relative paths are taken from here (the file's folder).
    allowed : set of str, optional
        Top-level keys the caller adds (a manifest job's ``name``); they are
        returned unchecked.
    """
    sch = schema()
    sections = {s for s, _, _ in sch.values() if s}
    out = {}

    def take(key, value, section):
        name = key.replace("-", "_")
        if section is None and allowed and name in allowed:
            out[name] = value
            return
        if name not in sch:
            raise TexfuseError(f"{where}: unknown key {f'[{section}] ' if section else ''}'{key}'")
        home, spec, _ = sch[name]
        if section is not None and section != home:
            raise TexfuseError(f"{where}: key '{key}' belongs in [{home}]" if home
                               else f"{where}: key '{key}' belongs at the top level")
        if name == "primitive_size" and isinstance(value, dict):  # {radius = 2} as well as ["radius=2"]
            value = [f"{k}={v}" for k, v in value.items()]
        try:
            value = spec.convert(value, key)
        except TexfuseError as exc:
            raise TexfuseError(f"{where}: {exc}") from None
        if name == "light" and len(value) == 0:  # it meant the default lights, silently
            raise TexfuseError(f"{where}: key '{key}' is an empty list: give at least one light (dir:X,Y,Z or "
                               "point:X,Y,Z), or leave the key out for the default lights")
        out[name] = _resolve(value, base) if base is not None and name in PATH_KEYS else value

    for key, value in table.items():
        if isinstance(value, dict) and key in sections:
            for k, v in value.items():
                take(k, v, key)
        elif isinstance(value, dict) and key.replace("-", "_") not in sch:
            raise TexfuseError(f"{where}: unknown section [{key}] (use {', '.join(sorted(sections))})")
        else:
            take(key, value, None)
    return out


def read_config(path) -> dict:
    """The checked options of the TOML config file at ``path`` (paths relative to its folder)."""
    path = Path(path)
    return options_from_table(read_toml(path), f"config '{path}'", base=path.parent)


@dataclass(frozen=True)
class Job:
    """Everything one ``texfuse run`` needs, checked: what ``pipeline.run`` is called with."""

    images: tuple = ()
    output: str | None = None
    mesh: MeshParams = field(default_factory=MeshParams)
    fusion: FusionParams = field(default_factory=FusionParams)
    mapping: MappingParams = field(default_factory=MappingParams)
    render: RenderParams = field(default_factory=lambda: RenderParams(size=RUN_SIZE))
    lights: tuple = DEFAULT_LIGHTS
    overwrite: bool = False

    def parameters(self) -> dict:
        """The stage parameters as plain dicts (``report.json``'s ``parameters``)."""
        return {"mesh": self.mesh.asdict(), "fusion": self.fusion.asdict(), "mapping": self.mapping.asdict(),
                "render": self.render.asdict(), "lights": list(self.lights)}


def job_from_options(options: dict, where: str = "") -> Job:
    """A :class:`Job` from checked options (``options_from_table``, the command line); missing keys take defaults.

    ``None`` values count as not given.
    """
    given = {k: v for k, v in options.items() if v is not None}
    stages = {}
    for section, cls in STAGES.items():
        names = {f.name for f in dataclasses.fields(cls)}
        kwargs = {k: v for k, v in given.items() if k in names}
        if cls is RenderParams:
            kwargs.setdefault("size", RUN_SIZE)
        try:
            stages[section] = cls(**kwargs)
        except TexfuseError as exc:
            raise TexfuseError(f"{where}: {exc}" if where else str(exc)) from None
    lights = tuple(given.get("light") or DEFAULT_LIGHTS)
    for spec in lights:
        light(spec, where)
    return Job(images=tuple(given.get("images") or ()), output=given.get("output"), lights=lights,
               overwrite=bool(given.get("overwrite", False)), **stages)


def light(spec: str, where: str = ""):
    """The light of a spec (``texfuse.lights.parse_light``); an error names the spec, after ``where``."""
    from .lights import parse_light

    try:
        return parse_light(spec)
    except TexfuseError as exc:
        text = str(exc) if f"'{spec}'" in str(exc) else f"light '{spec}': {exc}"
        raise TexfuseError(f"{where}: {text}" if where else text) from None


#: integer sizes of the primitives (the others are numbers)
_INTEGER_SIZES = ("subdivisions", "major_sections", "minor_sections", "segments", "sections")


def parse_primitive_size(items, option="--primitive-size") -> dict:
    """``["radius=2", "subdivisions=4"]`` -> ``{"radius": 2.0, "subdivisions": 4}``; a name given twice is refused."""
    size = {}
    for item in items or ():
        key, sep, value = str(item).partition("=")
        try:
            number = float(value)
        except ValueError:
            number = None
        if not sep or not key.strip() or number is None:
            raise TexfuseError(f"{option} '{item}' must be NAME=NUMBER, for example radius=2")
        key = key.strip()
        if key in size:
            raise TexfuseError(f"{option} '{item}': {key} is given twice")
        size[key] = int(number) if number.is_integer() and key in _INTEGER_SIZES else number
    return size
