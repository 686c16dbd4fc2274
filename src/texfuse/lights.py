"""Stage 7, the lights: ``DirectionalLight``, ``PointLight`` and ``parse_light``.

Conventions (SPEC section 9): L is the unit vector from the surface point toward
the light. A directional light's ``direction`` is the way the light travels, so
``L = -direction / |direction|``; a point light has ``L = normalize(position - P)``
and no fall-off unless ``attenuation`` asks for one. Lambert's law (paper eq. 7)
is ``cos theta = N . L``, clamped at 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import TexfuseError
from .geometry import check_vector
from .params import show


def _vec(value, name, n=3) -> np.ndarray:
    return check_vector(value, f"light `{name}`", n)


def _color_intensity(color, intensity):
    color = _vec(color, "color")
    if np.any(color < 0):
        raise TexfuseError(f"light `color` must be >= 0, got {show(color)}")
    try:
        intensity = float(intensity)
    except (TypeError, ValueError):
        raise TexfuseError(f"light `intensity` must be a number, got {show(intensity)}") from None
    if not (np.isfinite(intensity) and intensity >= 0):
        raise TexfuseError(f"light `intensity` must be a finite number >= 0, got {show(intensity)}")
    return color, intensity


@dataclass(eq=False)  # arrays inside: compare fields yourself
class DirectionalLight:
    """A light at infinity.

    Parameters
    ----------
    direction : (3,) float
        The way the light travels (not the zero vector); ``L = -direction / |direction|``.
    color : (3,) float, default (1, 1, 1)
        Linear RGB, 0..1 (larger values over-expose).
    intensity : float, default 1
    """

    direction: np.ndarray
    color: np.ndarray = (1.0, 1.0, 1.0)
    intensity: float = 1.0

    def __post_init__(self):
        self.direction = _vec(self.direction, "direction")
        if not np.linalg.norm(self.direction) > 0:
            raise TexfuseError("DirectionalLight `direction` must not be the zero vector")
        self.color, self.intensity = _color_intensity(self.color, self.intensity)

    @property
    def to_light(self) -> np.ndarray:
        """(3,) float64: the unit vector L toward the light."""
        return -self.direction / np.linalg.norm(self.direction)


@dataclass(eq=False)  # arrays inside: compare fields yourself
class PointLight:
    """A light at a point.

    Parameters
    ----------
    position : (3,) float
    color : (3,) float, default (1, 1, 1)
    intensity : float, default 1
    attenuation : (3,) float, default (1, 0, 0)
        Constant, linear, quadratic: the light is divided by
        ``a0 + a1 d + a2 d^2`` at distance d. The default is no fall-off.
    """

    position: np.ndarray
    color: np.ndarray = (1.0, 1.0, 1.0)
    intensity: float = 1.0
    attenuation: np.ndarray = (1.0, 0.0, 0.0)

    def __post_init__(self):
        self.position = _vec(self.position, "position")
        self.color, self.intensity = _color_intensity(self.color, self.intensity)
        self.attenuation = _vec(self.attenuation, "attenuation")
        if np.any(self.attenuation < 0) or not self.attenuation.sum() > 0:
            raise TexfuseError(f"PointLight `attenuation` must be >= 0 and not all 0, got {show(self.attenuation)}")


_KINDS = {"dir": "dir", "directional": "dir", "point": "point"}


def _numbers(text, spec, what):
    try:
        return [float(x) for x in text.split(",")]
    except ValueError:
        raise TexfuseError(f"light '{spec}': {what} must be numbers separated by commas, got '{text}'") from None


def parse_light(spec: str):
    """Parse a light from text, as the CLI's ``--light`` takes it.

    Forms: ``dir:X,Y,Z`` (a :class:`DirectionalLight` travelling along X, Y, Z)
    or ``point:X,Y,Z`` (a :class:`PointLight` at X, Y, Z), followed by optional
    ``:``-separated fields ``color=R,G,B`` (0..1), ``intensity=I``; a bare
    ``R,G,B`` is a colour and a bare number an intensity.

    Examples
    --------
    >>> parse_light("dir:1,-1,-1")
    DirectionalLight(direction=array([ 1., -1., -1.]), color=array([1., 1., 1.]), intensity=1.0)
    >>> parse_light("point:0,2,3:color=1,0.9,0.8:intensity=0.5").intensity
    0.5
    """
    if not isinstance(spec, str) or ":" not in spec:
        raise TexfuseError(f"light '{spec}' must look like dir:X,Y,Z or point:X,Y,Z")
    fields = spec.strip().split(":")
    kind = _KINDS.get(fields[0].strip().lower())
    if kind is None:
        raise TexfuseError(f"light '{spec}': unknown kind '{fields[0]}' (use dir or point)")
    xyz = _numbers(fields[1], spec, "the direction" if kind == "dir" else "the position")
    if len(xyz) != 3:
        raise TexfuseError(f"light '{spec}': needs 3 numbers X,Y,Z, got {len(xyz)}")
    kwargs = {}
    for field in fields[2:]:
        key, _, value = field.rpartition("=")
        key = key.strip().lower()
        if not key:
            key = "color" if "," in value else "intensity"
        if key in ("color", "colour", "c"):
            kwargs["color"] = _numbers(value, spec, "the colour")
        elif key in ("intensity", "i"):
            kwargs["intensity"] = _numbers(value, spec, "the intensity")[0]
        else:
            raise TexfuseError(f"light '{spec}': unknown field '{key}' (use color=R,G,B or intensity=I)")
    if kind == "dir":
        return DirectionalLight(direction=xyz, **kwargs)
    return PointLight(position=xyz, **kwargs)
