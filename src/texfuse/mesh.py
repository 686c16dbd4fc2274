"""Meshes: ``Mesh`` (geometry, maybe UVs), ``TexturedMesh`` (per-corner UVs + one texture).

Conventions (SPEC section 9): faces are counter-clockwise seen from the front;
UVs are per face corner, shape (F, 3, 2), origin at the bottom-left of the
texture as in OBJ and OpenGL.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import TexfuseError


def _as_vertices(vertices, name="vertices") -> np.ndarray:
    v = np.ascontiguousarray(vertices, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != 3:
        raise TexfuseError(f"`{name}` must have shape (V, 3), got {v.shape}")
    return v


def _as_faces(faces, n_vertices: int, name="faces") -> np.ndarray:
    f = np.asarray(faces)
    if f.size == 0:
        f = f.reshape(0, 3)
    if f.ndim != 2 or f.shape[1] != 3:
        raise TexfuseError(f"`{name}` must have shape (F, 3), got {f.shape}")
    if not np.issubdtype(f.dtype, np.integer):
        if not np.all(np.isfinite(f)) or np.any(f != np.round(f)):
            raise TexfuseError(f"`{name}` must hold integer vertex indices")
    f = np.ascontiguousarray(f, dtype=np.int64)
    if f.size and (f.min() < 0 or f.max() >= n_vertices):
        raise TexfuseError(
            f"`{name}` index out of range: indices span {f.min()}..{f.max()} but there are {n_vertices} vertices")
    return f


def _as_uvs(uvs, n_faces: int, name="uvs") -> np.ndarray:
    uv = np.ascontiguousarray(uvs, dtype=np.float64)
    if uv.shape != (n_faces, 3, 2):
        raise TexfuseError(f"`{name}` (shape {uv.shape}) must have shape (F, 3, 2) = ({n_faces}, 3, 2)")
    return uv


def _as_texture(texture, name="texture") -> np.ndarray:
    t = np.asarray(texture)
    if t.ndim == 2:
        t = np.repeat(t[:, :, None], 3, axis=2)
    if t.ndim != 3 or t.shape[2] not in (3, 4) or t.shape[0] < 1 or t.shape[1] < 1:
        raise TexfuseError(f"`{name}` must have shape (h, w, 3), got {t.shape}")
    if t.dtype != np.uint8:
        t = np.clip(np.rint(t), 0, 255).astype(np.uint8)
    return np.ascontiguousarray(t[:, :, :3])


@dataclass
class Mesh:
    """A triangle mesh.

    Attributes
    ----------
    vertices : (V, 3) float64
    faces : (F, 3) int64, counter-clockwise seen from the front
    uvs : (F, 3, 2) float64 or None
        The file's own per-corner UVs, when it had them.
    texture : (h, w, 3) uint8 or None
        The file's own texture image, when it had one.
    name : str
    """

    vertices: np.ndarray
    faces: np.ndarray
    uvs: np.ndarray | None = None
    texture: np.ndarray | None = None
    name: str = ""

    def __post_init__(self):
        self.vertices = _as_vertices(self.vertices)
        self.faces = _as_faces(self.faces, len(self.vertices))
        if self.uvs is not None:
            self.uvs = _as_uvs(self.uvs, len(self.faces))
        if self.texture is not None:
            self.texture = _as_texture(self.texture)


@dataclass
class TexturedMesh:
    """A mesh with per-corner UVs and one texture (the atlas).

    Attributes
    ----------
    vertices : (V, 3) float64
    faces : (F, 3) int64
    uvs : (F, 3, 2) float64, origin at the bottom-left of ``texture``
    texture : (h, w, 3) uint8
    """

    vertices: np.ndarray
    faces: np.ndarray
    uvs: np.ndarray
    texture: np.ndarray

    def __post_init__(self):
        self.vertices = _as_vertices(self.vertices)
        self.faces = _as_faces(self.faces, len(self.vertices))
        self.uvs = _as_uvs(self.uvs, len(self.faces))
        self.texture = _as_texture(self.texture)
