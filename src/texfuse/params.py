"""The parameters of every stage, each declared once: default, allowed values, one-line help.

One frozen dataclass per stage holds a stage's options:

- :class:`FusionParams`: ``texfuse.fuse`` (SPEC stages 0-4);
- :class:`MappingParams`: ``texfuse.map_texture`` (stages 5-6);
- :class:`RenderParams`: ``texfuse.render`` (stage 7);
- :class:`MeshParams`: the object of a run (a mesh file or a built-in primitive).

Each field is made by :func:`param`, which stores a :class:`Spec` (the kind of
value, its choices or range, its help text and how the command line spells
it) in the field's metadata. Making a dataclass checks and converts every
field (``FusionParams(smooth_passes=-1)`` raises a ``TexfuseError`` naming
``smooth_passes``), so a stage validates its keyword arguments in one line.
The CLI builds its options, the TOML config its keys and ``report.json`` its
``parameters`` (``dataclasses.asdict``) from the same fields: a new option is
one new field.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .errors import TexfuseError

__all__ = ["Spec", "param", "FusionParams", "MappingParams", "RenderParams", "MeshParams",
           "STAGES", "show", "check_value", "spec_of", "fields_of"]


def show(value) -> str:
    """A value as a user wrote it: numbers as numbers (``1.0``, not ``np.float64(1.0)``), text quoted."""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, (list, tuple)):
        inner = ", ".join(show(v) for v in value)
        return f"[{inner}]" if isinstance(value, list) else f"({inner}{',' if len(value) == 1 else ''})"
    if isinstance(value, str):
        return repr(value)
    if isinstance(value, float) and value.is_integer() and abs(value) < 1e16:
        return repr(value)
    return repr(value) if isinstance(value, (bool, int, float, type(None))) else f"a {type(value).__name__}"


# ---------------------------------------------------------------------------
# one parameter

@dataclass(frozen=True)
class Spec:
    """What one parameter accepts and how the command line and config spell it.

    Attributes
    ----------
    kind : str
        ``"choice"`` (one of ``choices``), ``"int"``, ``"float"``, ``"bool"``,
        ``"floats"`` (a non-empty sequence of floats), ``"rgb"`` (three
        numbers in ``lo..hi``, or one for all three with ``allow_scalar``),
        ``"size"`` (``(W, H)`` from ``"WxH"``, an int or a pair), ``"scale"``
        (one of ``choices`` or a positive number), ``"text"``, ``"texts"``
        (a list of strings) or ``"path"``.
    help : str
        One line, without the default (the CLI adds it).
    choices : tuple
        For ``choice`` and ``scale``.
    lo, hi : float or None
        Bounds (inclusive unless ``lo_open`` / ``hi_open``).
    optional : bool
        ``None`` is allowed (and means what ``none_means`` says).
    none_means : str
        Help text for ``None``, e.g. ``"max(16, H*W/10000)"``.
    flag : str
        The command-line option; default ``--name-with-dashes``.
    metavar : str
    none_word : str
        A word the command line and config accept for ``None`` (``"none"``).
    cli : bool
        False: a library-only parameter (no command-line option).
    """

    kind: str
    help: str
    choices: tuple = ()
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    optional: bool = False
    none_means: str = ""
    flag: str = ""
    metavar: str | None = None
    none_word: str = ""
    allow_scalar: bool = False
    cli: bool = True

    # -- checking ----------------------------------------------------------
    def _range(self) -> str:
        lo = None if self.lo is None else f"{'>' if self.lo_open else '>='} {_num(self.lo)}"
        hi = None if self.hi is None else f"{'<' if self.hi_open else '<='} {_num(self.hi)}"
        if lo and hi and not self.lo_open and not self.hi_open:
            return f"in {_num(self.lo)}..{_num(self.hi)}"
        return " and ".join(x for x in (lo, hi) if x)

    def expected(self) -> str:
        """What the parameter must be, in words (for messages and help)."""
        rng = self._range()
        if self.kind == "choice":
            what = "one of " + ", ".join(map(str, self.choices))
        elif self.kind == "scale":
            what = ", ".join(self.choices) + " or a number " + (rng or "> 0")
        elif self.kind == "int":
            what = "an integer" + (f" {rng}" if rng else "")
        elif self.kind == "float":
            what = "a finite number" + (f" {rng}" if rng else "")
        elif self.kind == "floats":
            what = "one or more finite numbers" + (f" {rng}" if rng else "")
        elif self.kind == "rgb":
            what = ("one number or " if self.allow_scalar else "") + f"three numbers {rng}"
        elif self.kind == "size":
            what = f"a size WxH, each side {rng}"
        elif self.kind == "bool":
            what = "true or false"
        elif self.kind == "texts":
            what = "a list of strings"
        else:
            what = "a string"
        return what + (f" or {self.none_word}" if self.optional and self.none_word else "")

    def _bad(self, name: str, value) -> TexfuseError:
        return TexfuseError(f"`{name}` must be {self.expected()}, got {show(value)}")

    def _in_range(self, v: float) -> bool:
        if self.lo is not None and (v < self.lo or (self.lo_open and v == self.lo)):
            return False
        if self.hi is not None and (v > self.hi or (self.hi_open and v == self.hi)):
            return False
        return True

    def _number(self, name: str, value, whole: bool):
        given = value
        if isinstance(value, str):
            try:
                value = float(value.strip())
            except ValueError:
                raise self._bad(name, given) from None
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
            raise self._bad(name, given)
        v = float(value)
        if not math.isfinite(v) or not self._in_range(v) or (whole and not v.is_integer()):
            raise self._bad(name, given)
        return int(v) if whole else v

    def convert(self, value, name: str):
        """``value`` checked and in its canonical form (tuple, int, float, str); TexfuseError naming ``name``."""
        if value is None or (self.none_word and isinstance(value, str) and value.strip().lower() == self.none_word):
            if self.optional:
                return None
            raise self._bad(name, value)
        k = self.kind
        if k == "choice":
            if isinstance(value, str) and value in self.choices:
                return value
            raise self._bad(name, value)
        if k == "bool":
            if isinstance(value, (bool, np.bool_)):
                return bool(value)
            raise self._bad(name, value)
        if k == "int":
            return self._number(name, value, whole=True)
        if k == "float":
            return self._number(name, value, whole=False)
        if k == "scale":
            if isinstance(value, str) and value in self.choices:
                return value
            return self._number(name, value, whole=False)
        if k == "floats":
            items = _items(value)
            if not items:
                raise self._bad(name, value)
            return tuple(self._number(name, v, whole=False) for v in items)
        if k == "rgb":
            items = _items(value)
            if self.allow_scalar and len(items) == 1:
                items = items * 3
            if len(items) != 3:
                raise self._bad(name, value)
            try:
                return tuple(self._number(name, v, whole=False) for v in items)
            except TexfuseError:
                raise self._bad(name, value) from None
        if k == "size":
            return _size(value, name, self)
        if k in ("text", "path"):
            if isinstance(value, str) or (k == "path" and hasattr(value, "__fspath__")):
                return str(value) if k == "text" else value
            raise self._bad(name, value)
        if k == "texts":
            if isinstance(value, str):
                value = [value]
            if isinstance(value, (list, tuple)) and all(isinstance(v, str) for v in value):
                return tuple(value)
            raise self._bad(name, value)
        raise AssertionError(f"unknown kind {k}")

    # -- the command line --------------------------------------------------
    def option(self, name: str) -> str:
        """The command-line flag."""
        return self.flag or "--" + name.replace("_", "-")

    def default_text(self, default) -> str:
        """The default as the help and the README show it ("" when there is none)."""
        if default is None:
            return self.none_means
        if self.kind == "size":
            return f"{default[0]}x{default[1]}"
        if self.kind == "rgb" and self.allow_scalar and len(set(default)) == 1:
            return _num(default[0])
        if self.kind in ("rgb", "floats", "texts"):
            return ",".join(_num(v) for v in default)
        if self.kind == "bool":
            return "on" if default else "off"
        return _num(default) if isinstance(default, (int, float)) else str(default)


def _num(v) -> str:
    """A number without a needless ``.0``."""
    if isinstance(v, float) and v.is_integer() and abs(v) < 1e16:
        return str(int(v))
    return str(v)


def _items(value) -> list:
    """A sequence from a list, a tuple, an array, a number, or text separated by commas or spaces."""
    if isinstance(value, str):
        return [t for t in value.replace(",", " ").split() if t]
    if isinstance(value, np.ndarray):
        return value.reshape(-1).tolist()
    if isinstance(value, (list, tuple)):
        out = []
        for v in value:  # the CLI gives ["0,0,0"] or ["0", "0", "0"]
            out.extend(_items(v) if isinstance(v, str) else [v])
        return out
    return [value]


def _size(value, name: str, spec: Spec) -> tuple[int, int]:
    """``(W, H)`` from ``"WxH"``, ``"N"``, an int or a pair."""
    if isinstance(value, str):
        parts = value.lower().replace("*", "x").split("x")
        if len(parts) not in (1, 2) or not all(p.strip().isdigit() for p in parts):
            raise TexfuseError(f"`{name}` must look like 1024x768, got {show(value)}")
        items = [int(p) for p in parts]
    else:
        items = _items(value)
    if len(items) == 1:
        items = items * 2
    if len(items) != 2:
        raise spec._bad(name, value)
    try:
        w, h = (spec._number(name, v, whole=True) for v in items)
    except TexfuseError:
        raise spec._bad(name, value) from None
    return w, h


def param(default, kind: str, help: str, **spec) -> Any:
    """A dataclass field with its :class:`Spec` in the metadata (see the module docstring)."""
    return dataclasses.field(default=default, metadata={"spec": Spec(kind=kind, help=help, **spec)})


def spec_of(cls, name: str) -> Spec:
    """The :class:`Spec` of field ``name`` of a params dataclass."""
    return cls.__dataclass_fields__[name].metadata["spec"]


def fields_of(cls) -> list:
    """The dataclass fields of a params class, in declaration order."""
    return list(dataclasses.fields(cls))


def check_value(cls, field: str, value, name: str | None = None):
    """``value`` checked against field ``field`` of ``cls``; errors name ``name`` (default ``field``).

    Stage functions whose own keyword differs from the field's (``segment(levels=...)``
    for ``FusionParams.seg_levels``) check with their own name this way.
    """
    return spec_of(cls, field).convert(value, name or field)


class _Params:
    """Shared behaviour of the params dataclasses: check every field on construction."""

    def __post_init__(self):
        for f in dataclasses.fields(self):
            object.__setattr__(self, f.name, f.metadata["spec"].convert(getattr(self, f.name), f.name))
        self._check_together()

    def _check_together(self) -> None:
        """Checks that involve several fields (none by default)."""

    @classmethod
    def from_kwargs(cls, where: str = "", **kwargs):
        """Make the params from keyword arguments; an unknown keyword is a TexfuseError naming it."""
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(kwargs) - names)
        if unknown:
            raise TexfuseError(f"{where or cls.__name__}: unknown parameter{'s' if len(unknown) > 1 else ''} "
                               f"{', '.join(f'`{u}`' for u in unknown)} (known: {', '.join(sorted(names))})")
        return cls(**kwargs)

    @classmethod
    def coerce(cls, value, where: str = ""):
        """``value`` as this params class: an instance, a dict of keyword arguments, or None (defaults)."""
        if isinstance(value, cls):
            return value
        if value is None:
            return cls()
        if isinstance(value, dict):
            return cls.from_kwargs(where, **value)
        raise TexfuseError(f"{where or cls.__name__} must be a {cls.__name__} or a dict, got {type(value).__name__}")

    def kwargs(self) -> dict:
        """The fields as keyword arguments of the stage function (``fuse(images, **p.kwargs())``)."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    def asdict(self) -> dict:
        """The fields as a JSON-ready dict (tuples as lists)."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(self).items()}

    def replace(self, **changes):
        """A copy with some fields changed (and checked)."""
        return dataclasses.replace(self, **changes)


# ---------------------------------------------------------------------------
# the stages

MODES = ("paper", "quality")
ALIGN_MODELS = ("translation", "similarity", "affine", "homography")
PIXEL_RULES = ("scan", "max", "min", "mean")
SEEDS = ("max", "min")
SEG_METHODS = ("arrows", "marker")
SELECTS = ("both", "contrast", "entropy")
#: texfuse refuses inputs with more pixels than this unless told otherwise (10k x 10k)
MAX_PIXELS = 10**8


@dataclass(frozen=True)
class FusionParams(_Params):
    """Parameters of ``texfuse.fuse`` (SPEC stages 0-4); the defaults are the paper's method."""

    mode: str = param("paper", "choice", "`paper`: the paper's method (SPEC stages 1-4); `quality`: the improved mode beyond the paper",
                      choices=MODES)
    align: str | None = param(None, "choice", "register inputs 1.. to input 0 before fusing: `translation`, `similarity`, `affine` or `homography`",
                              choices=ALIGN_MODELS, optional=True, none_word="none", none_means="none",
                              metavar="MODEL")
    pixel_rule: str = param("scan", "choice", "stage 1: `scan` (the paper's variance fusion: from the max (min) seed, each pixel in raster order takes the input value nearest the mean of its 8 neighbours), or the classic `max`, `min`, `mean`",
                            choices=PIXEL_RULES)
    seed: str = param("max", "choice", "the scan's seed and tie rule: `max` or `min`", choices=SEEDS)
    seg_method: str = param("arrows", "choice", "stage 2: `arrows` (the paper's watershed) or `marker` (scikit-image's marker watershed)",
                            choices=SEG_METHODS)
    smooth_passes: int = param(2, "int", "3 x 3 mean filter passes (paper eq. 1)", lo=0, hi=100, metavar="N")
    seg_levels: int = param(20, "int", "gray-level reduction to N + 1 levels (paper eq. 2)", lo=1, hi=255,
                            metavar="N")
    arrow_threshold: int = param(2, "int", "a pixel receiving more arrows than this (more lower neighbours) is a dam", lo=0, hi=8,
                                 metavar="N")
    dam_width: int = param(1, "int", "3 x 3 dilations that close the dams", lo=0, hi=64, metavar="N")
    min_region: int | None = param(None, "int", "smaller regions, like the dams, take the label of the nearest region; 0 keeps all",
                                   lo=0, optional=True, none_word="auto", none_means="auto: max(16, H*W/10000)",
                                   metavar="PIXELS")
    glcm_levels: int = param(256, "int", "gray levels of the co-occurrence matrices (stage 3)", lo=2, hi=256,
                             metavar="N")
    distances: tuple = param((1.0,), "floats", "GLCM pixel-pair distances", lo=0, hi=1024, metavar="D")
    angles: tuple = param((0.0,), "floats", "GLCM pixel-pair angles in radians, as in scikit-image (0: the right neighbour); features are averaged over all offsets",
                          lo=-100.0, hi=100.0, metavar="RAD")
    select: str = param("both", "choice", "stage 4 score: `both` (contrast / max + entropy / max), `contrast` or `entropy`", choices=SELECTS)
    feather: float = param(0.0, "float", "blend across region borders with a Gaussian of this sigma in pixels; 0 pastes regions as they are",
                           lo=0.0, hi=256.0, metavar="SIGMA")
    confidence: float = param(32.0, "float", "`--mode quality`: a pixel decides alone when its focus evidence beats "
                              "the runner-up by more than this many times the noise level, else its 3 x 3 "
                              "neighbourhood decides", lo=0.0, hi=1e6, metavar="C")
    blur_sigma: float | None = param(None, "float", "`--mode quality`: the Gaussian blur scale of the out-of-focus "
                                     "inputs, in pixels", lo=0.03, hi=100.0, optional=True, none_word="auto",
                                     none_means="auto: estimated", metavar="PX")
    resize: bool = param(False, "bool", "resize every image to the size of the first instead of refusing different sizes")
    allow_single: bool = param(False, "bool", "accept a single image (it passes through)")
    max_pixels: int = param(MAX_PIXELS, "int", "refuse an input image with more pixels than this (read from its header, before decoding)", lo=1,
                            metavar="N")


MAPPINGS = ("segments", "uv")
CHART_METHODS = ("planar", "triangles")
PROJECTIONS = ("auto", "mesh", "spherical", "cylindrical", "box")
TEXEL_SCALES = ("auto", "cover")


@dataclass(frozen=True)
class MappingParams(_Params):
    """Parameters of ``texfuse.map_texture`` (SPEC stages 5-6)."""

    mapping: str = param("segments", "choice", "`segments`: each fused region onto a compatible chart of the mesh in an atlas (the paper's method); `uv`: the whole fused texture through plain UVs",
                         choices=MAPPINGS)
    charts: str = param("planar", "choice", "`planar`: charts grown over edge-adjacent faces within `--chart-angle` of the seed normal; `triangles`: one chart per face",
                        choices=CHART_METHODS)
    chart_angle: float = param(30.0, "float", "largest angle, in degrees, between a planar chart's faces and its seed face",
                               lo=0.0, hi=180.0, metavar="DEG")
    texel_scale: Any = param("auto", "scale", "world units per texel side: `auto` (typical charts fit typical segments, at most `--max-magnification` times `cover`), `cover` (the texture covers the mesh's area once) or a number",
                             choices=TEXEL_SCALES, lo=1e-100, hi=1e100, metavar="SCALE")  # squares stay finite
    tol: float = param(2.0, "float", "a segment and a chart are compatible when their area ratio is within [1/tol, tol]",
                       lo=1.0, lo_open=True, hi=1e6, metavar="TOL")
    max_magnification: float = param(2.0, "float", "`--texel-scale auto` magnifies a segment at most this many times beyond `cover`; charts that no segment fits then get the fused texture at the `cover` scale (a large number: SPEC's rule)",
                                     lo=1.0, hi=1e6, metavar="X")
    projection: str = param("auto", "choice", "`--mapping uv`: `mesh` (its own UVs), `spherical`, `cylindrical`, `box`; `auto` uses the mesh's UVs when it has them, else box", choices=PROJECTIONS)
    padding: int = param(4, "int", "padding around each atlas tile, from the fused texture around it (edge texels repeated with `--seam-blend 0`); at least 4 for `segments`", lo=0, hi=256,
                         metavar="TEXELS")
    outside_color: tuple | None = param(None, "rgb", "colour of a tile's texels outside its segment, 0..255 each",
                                        lo=0.0, hi=255.0, optional=True, none_word="none",
                                        none_means="the fused texture around it", metavar="R,G,B")
    exact_limit: int = param(10**6, "int", "the exact assignment while segments x charts is at most this, else the greedy one",
                             lo=0, hi=10**9, metavar="N")
    seam_blend: int = param(8, "int", "`segments`: over this many texels on each side of a chart border, blend in the texture of the chart across, so colour is continuous across borders; 0 keeps the paper's hard seams",
                            lo=0, hi=256, metavar="TEXELS")

    def _check_together(self) -> None:
        if self.mapping == "segments" and self.padding < 4:
            raise TexfuseError(f"`padding` must be an integer >= 4 for mapping='segments', got {self.padding}")


SHADINGS = ("smooth", "flat")
SAMPLINGS = ("bilinear", "nearest")
WRAPS = ("clamp", "repeat")
#: largest rendered side, supersampling included
MAX_RENDER_SIZE = 16384


@dataclass(frozen=True)
class RenderParams(_Params):
    """Parameters of ``texfuse.render`` (SPEC stage 7) besides the mesh, camera and lights."""

    size: tuple = param((512, 512), "size", "image size", lo=1, hi=MAX_RENDER_SIZE, metavar="WxH")
    shading: str = param("smooth", "choice", "`flat` (face normals, paper Fig. 10a) or `smooth` (vertex normals, Fig. 10b)",
                         choices=SHADINGS)
    sampling: str = param("bilinear", "choice", "texture sampling: `bilinear` or `nearest`", choices=SAMPLINGS)
    wrap: str = param("clamp", "choice", "texture wrap: `clamp` or `repeat`", choices=WRAPS)
    ambient: tuple = param((0.1, 0.1, 0.1), "rgb", "ambient light: one number, or R,G,B", lo=0.0, hi=100.0,
                           allow_scalar=True, metavar="A")
    specular: float = param(0.0, "float", "Blinn-Phong weight (white, only where N . L > 0); 0 turns it off", lo=0.0, hi=100.0,
                            metavar="W")
    shininess: float = param(32.0, "float", "Blinn-Phong exponent", lo=0.0, lo_open=True, hi=1e4, metavar="E")
    background: tuple = param((0.0, 0.0, 0.0), "rgb", "background colour, R,G,B in 0..255", lo=0.0, hi=255.0,
                              metavar="R,G,B")
    cull_backfaces: bool = param(False, "bool", "skip back faces", flag="--cull")
    ssaa: int = param(1, "int", "supersampling factor", lo=1, hi=16, metavar="N")
    crease_angle: float = param(30.0, "float", "smooth shading averages normals only over faces less than this "
                                "angle apart, degrees (180: over every welded vertex)", lo=0.0, hi=180.0,
                                metavar="DEG")

    def _check_together(self) -> None:
        if max(self.size) * self.ssaa > MAX_RENDER_SIZE:
            raise TexfuseError(f"`size` {self.size[0]}x{self.size[1]} with `ssaa` {self.ssaa} exceeds "
                               f"{MAX_RENDER_SIZE} samples per side")


PRIMITIVES = ("sphere", "torus", "cube", "plane", "cylinder")


@dataclass(frozen=True)
class MeshParams(_Params):
    """The object of a run: a mesh file or a built-in primitive with its sizes."""

    mesh: Any = param(None, "path", "the object: OBJ, PLY, STL, OFF, GLB or glTF (quads and polygons are triangulated)", optional=True, metavar="FILE")
    primitive: str | None = param(None, "choice", "a built-in object: sphere, torus, cube, plane, cylinder", choices=PRIMITIVES,
                                  optional=True, metavar="NAME")
    primitive_size: tuple = param((), "texts", "a size of the primitive, repeatable (each name once): sphere `radius`, `subdivisions`; torus `major_radius`, `minor_radius`, `major_sections`, `minor_sections`; cube `size`; plane `size`, `segments`; cylinder `radius`, `height`, `sections`",
                                  metavar="NAME=NUMBER")

    def _check_together(self) -> None:
        if self.mesh is not None and self.primitive is not None:
            raise TexfuseError("give one of `mesh` (--mesh FILE) or `primitive` (--primitive NAME), not both")
        if self.mesh is not None and self.primitive_size:
            raise TexfuseError("`primitive_size` (--primitive-size) goes with --primitive, not --mesh")


#: config section -> params class, in the order the CLI's help lists them
STAGES = {"mesh": MeshParams, "fusion": FusionParams, "mapping": MappingParams, "render": RenderParams}
