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


# ---------------------------------------------------------------------------
# loading

#: file suffixes ``load_mesh`` reads (through trimesh)
MESH_FORMATS = (".obj", ".ply", ".stl", ".off", ".glb", ".gltf")


def load_mesh(path) -> Mesh:
    """Read a triangle mesh from an OBJ, PLY, STL, OFF or GLB file (through trimesh).

    Quads and polygons are triangulated (by trimesh, as fans); the file's own
    per-corner UVs and its texture image are kept when present. The faces are
    taken as they are in the file (``process=False``): nothing is merged or
    dropped here, so degenerate faces, duplicate faces and non-finite vertices
    reach the chart stage, which skips and counts them (SPEC stage 5). A GLB
    or glTF scene with several meshes is flattened into one, transforms applied.

    Parameters
    ----------
    path : str or Path
        The mesh file.

    Returns
    -------
    Mesh
        ``vertices (V, 3) float64``, ``faces (F, 3) int64``, ``uvs (F, 3, 2)``
        or None, ``texture (h, w, 3) uint8`` or None, ``name`` the file stem.

    Raises
    ------
    FileNotFoundError
        When ``path`` does not exist.
    TexfuseError
        Unknown suffix, a file trimesh cannot read, a point cloud, a mesh
        with no faces, or face indices out of range.

    Examples
    --------
    >>> import trimesh  # doctest: +SKIP
    >>> trimesh.creation.icosphere(subdivisions=2).export("ball.ply")  # doctest: +SKIP
    >>> load_mesh("ball.ply").faces.shape  # doctest: +SKIP
    (320, 3)
    """
    from pathlib import Path

    import trimesh

    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(2, "No such file or directory", str(path))
    if path.is_dir():
        raise TexfuseError(f"mesh '{path}' is a folder, not a file")
    suffix = path.suffix.lower()
    if suffix not in MESH_FORMATS:
        raise TexfuseError(f"mesh '{path}': unknown format '{path.suffix}' (use {', '.join(MESH_FORMATS)})")
    try:
        loaded = trimesh.load(str(path), process=False)
    except Exception as exc:  # trimesh raises many types for unreadable files
        raise TexfuseError(f"mesh '{path}': cannot read it ({type(exc).__name__}: {exc})".splitlines()[0]) from None
    if isinstance(loaded, trimesh.Scene):
        meshes = [g for g in loaded.dump() if isinstance(g, trimesh.Trimesh)] if loaded.geometry else []
        if not meshes:
            raise TexfuseError(f"mesh '{path}': no triangle faces in the file")
        loaded = meshes[0] if len(meshes) == 1 else trimesh.util.concatenate(meshes)
    if isinstance(loaded, trimesh.PointCloud) or not isinstance(loaded, trimesh.Trimesh):
        raise TexfuseError(f"mesh '{path}': a point cloud, not a mesh (it has no faces)")
    faces = np.asarray(loaded.faces)
    if faces.size == 0 or len(loaded.vertices) == 0:
        raise TexfuseError(f"mesh '{path}': no faces")
    vertices = np.asarray(loaded.vertices, dtype=np.float64)
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise TexfuseError(f"mesh '{path}': face index out of range (0..{len(vertices) - 1})")
    uvs, texture = _trimesh_uvs_texture(loaded, faces)
    return Mesh(vertices, faces, uvs=uvs, texture=texture, name=path.stem)


def _trimesh_uvs_texture(tm, faces):
    """Per-corner UVs and the texture image of a trimesh, each or both None."""
    visual = getattr(tm, "visual", None)
    uv = getattr(visual, "uv", None)
    uvs = None
    if uv is not None and len(uv) == len(tm.vertices):
        uv = np.asarray(uv, dtype=np.float64)[:, :2]
        if np.all(np.isfinite(uv)):
            uvs = uv[faces]
    texture = None
    material = getattr(visual, "material", None)
    image = getattr(material, "baseColorTexture", None) or getattr(material, "image", None)
    if image is not None:
        texture = np.asarray(image.convert("RGB"))
    return uvs, texture


# ---------------------------------------------------------------------------
# built-in primitives

def _grid(nu: int, nv: int):
    """Faces (2 nu nv, 3) of an (nv + 1) x (nu + 1) vertex grid, counter-clockwise in (u, v)."""
    i, j = np.meshgrid(np.arange(nv), np.arange(nu), indexing="ij")
    a = (i * (nu + 1) + j).ravel()
    b, c, d = a + 1, a + nu + 2, a + nu + 1
    return np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)]).astype(np.int64)


def _plane(size=2.0, segments=1):
    """A square in z = 0, side ``size``, ``segments`` x ``segments`` quads, normal +z, with UVs 0..1."""
    n = int(segments)
    t = np.linspace(0.0, 1.0, n + 1)
    u, v = np.meshgrid(t, t)
    uv = np.stack([u.ravel(), v.ravel()], 1)
    vertices = np.column_stack([(uv - 0.5) * float(size), np.zeros(len(uv))])
    faces = _grid(n, n)
    return vertices, faces, uv[faces]


#: a primitive with more faces than this is refused (about 2 GB of mesh arrays)
MAX_PRIMITIVE_FACES = 20_000_000


def primitive(name: str, **size) -> Mesh:
    """A built-in mesh: ``sphere``, ``torus``, ``cube``, ``plane``, ``cylinder``.

    All are centred on the origin, outward-facing (counter-clockwise seen from
    outside) and closed except the plane. Only the plane has UVs (0..1 over
    the square); the others get theirs from ``map_texture``.

    Parameters
    ----------
    name : str
        One of ``"sphere"``, ``"torus"``, ``"cube"``, ``"plane"``, ``"cylinder"``.
    **size
        sphere: ``radius=1.0, subdivisions=3`` (icosphere, 20 * 4**subdivisions faces);
        torus: ``major_radius=1.0, minor_radius=0.35, major_sections=64, minor_sections=32``;
        cube: ``size=2.0`` (edge length; 12 faces);
        plane: ``size=2.0, segments=1`` (in z = 0, normal +z);
        cylinder: ``radius=1.0, height=2.0, sections=32`` (axis z).

    Returns
    -------
    Mesh

    Examples
    --------
    >>> primitive("cube").faces.shape
    (12, 3)
    >>> primitive("sphere", subdivisions=1).faces.shape
    (80, 3)
    """
    import trimesh.creation as creation

    defaults = {
        "sphere": {"radius": 1.0, "subdivisions": 3},
        "torus": {"major_radius": 1.0, "minor_radius": 0.35, "major_sections": 64, "minor_sections": 32},
        "cube": {"size": 2.0},
        "plane": {"size": 2.0, "segments": 1},
        "cylinder": {"radius": 1.0, "height": 2.0, "sections": 32},
    }
    if name not in defaults:
        raise TexfuseError(f"`primitive` name '{name}' is unknown (use {', '.join(defaults)})")
    unknown = sorted(set(size) - set(defaults[name]))
    if unknown:
        raise TexfuseError(f"`primitive` '{name}' has no size parameter {', '.join(unknown)} "
                           f"(it takes {', '.join(defaults[name])})")
    p = {**defaults[name], **size}
    for key, value in p.items():
        if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
            raise TexfuseError(f"`{key}` of primitive '{name}' must be a number, got {value!r}")
        integer = key in ("subdivisions", "major_sections", "minor_sections", "segments", "sections")
        low = (0 if key == "subdivisions" else 3 if "sections" in key else 1) if integer else 0.0
        if not np.isfinite(value) or value < low or (not integer and value == 0) or (integer and value != int(value)):
            raise TexfuseError(f"`{key}` of primitive '{name}' must be {'an integer >= ' + str(low) if integer else 'a positive number'}, got {value!r}")
    if name == "sphere" and p["subdivisions"] > 8:
        raise TexfuseError(f"`subdivisions` of primitive 'sphere' must be at most 8, got {p['subdivisions']}")
    faces = {"sphere": lambda: 20 * 4 ** int(p["subdivisions"]),
             "torus": lambda: 2 * int(p["major_sections"]) * int(p["minor_sections"]),
             "cylinder": lambda: 4 * int(p["sections"]),
             "plane": lambda: 2 * int(p["segments"]) ** 2, "cube": lambda: 12}[name]()
    if faces > MAX_PRIMITIVE_FACES:
        sizes = ", ".join(f"{k}={v}" for k, v in size.items())
        raise TexfuseError(f"primitive '{name}' with {sizes} would have {faces} faces, more than "
                           f"{MAX_PRIMITIVE_FACES}; use smaller sizes")
    uvs = None
    if name == "sphere":
        tm = creation.icosphere(subdivisions=int(p["subdivisions"]), radius=float(p["radius"]))
    elif name == "torus":
        tm = creation.torus(major_radius=float(p["major_radius"]), minor_radius=float(p["minor_radius"]),
                            major_sections=int(p["major_sections"]), minor_sections=int(p["minor_sections"]))
    elif name == "cube":
        tm = creation.box(extents=(float(p["size"]),) * 3)
    elif name == "cylinder":
        tm = creation.cylinder(radius=float(p["radius"]), height=float(p["height"]), sections=int(p["sections"]))
    else:
        vertices, faces, uvs = _plane(p["size"], int(p["segments"]))
        return Mesh(vertices, faces, uvs=uvs, name="plane")
    return Mesh(np.asarray(tm.vertices, dtype=np.float64), np.asarray(tm.faces), name=name)
