"""Mesh geometry in one place: welding, face geometry and equal-row grouping.

Charts (stage 5), the rasteriser (stage 7) and the exporters all weld
vertices, compute face normals and group equal rows; they do it through the
functions here, so each is written once.
"""

from __future__ import annotations

import threading

import numpy as np


def weld(vertices: np.ndarray) -> tuple[np.ndarray, int]:
    """Group vertices at exactly the same position (``-0.0`` and ``0.0`` are one position).

    Parameters
    ----------
    vertices : (V, 3) float64

    Returns
    -------
    group : (V,) int64
        Group id of each vertex, 0..G-1 in order of first appearance. NaN
        vertices weld only with bit-identical NaNs.
    count : int
        G, the number of distinct positions.
    """
    from ._kernels.geometry import weld_kernel
    from .mesh import _as_vertices

    v = _as_vertices(vertices)
    bits = (v + 0.0).view(np.int64)  # + 0.0 turns -0.0 into 0.0
    group = np.empty(len(v), np.int64)
    count = weld_kernel(bits, group)
    return group, int(count)


def group_rows(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Groups of equal rows of ``rows (N, k)``, numbered in lexicographic order of the rows.

    Returns
    -------
    inverse : (N,) int64
        The group of every row.
    first : (G,) int64
        The first row (in order) of every group; ``rows[first]`` are the
        distinct rows, sorted.
    """
    rows = np.asarray(rows)
    n = rows.shape[0]
    if n == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    order = np.lexsort(rows.T[::-1])  # stable: equal rows keep their order
    s = rows[order]
    new = np.ones(n, dtype=bool)
    new[1:] = np.any(s[1:] != s[:-1], axis=1)
    inverse = np.empty(n, dtype=np.int64)
    inverse[order] = np.cumsum(new) - 1
    return inverse, order[new].astype(np.int64)


def face_geometry(vertices: np.ndarray, faces: np.ndarray):
    """Corners, doubled-area vectors, areas and a skip mask of every face (one kernel pass).

    Parameters
    ----------
    vertices : (V, 3) float64
    faces : (F, 3) int64

    Returns
    -------
    corners : (F, 3, 3) float64
        Vertex positions of each face's corners.
    cross : (F, 3) float64
        (b - a) x (c - a): normal times twice the area (right-hand rule); 0
        for a face with a non-finite corner.
    area : (F,) float64
    non_finite, zero_area : (F,) bool
        A corner is NaN or infinite; the face has no area (its cross product
        is below 1e-12 of its longest edge squared, or exactly zero).
    """
    from ._kernels.geometry import face_geometry as face_geometry_kernel

    n = len(faces)
    corners, cross, area = np.empty((n, 3, 3)), np.empty((n, 3)), np.empty(n)
    non_finite, zero_area = np.empty(n, dtype=bool), np.empty(n, dtype=bool)
    face_geometry_kernel(vertices, faces, corners, cross, area, non_finite, zero_area)
    return corners, cross, area, non_finite, zero_area


# ---------------------------------------------------------------------------
# scratch buffers

class Workspace:
    """Scratch arrays kept from one call to the next, so large per-face buffers are not faulted in anew.

    ``array(name, shape, dtype)`` returns an uninitialised array backed by the
    buffer kept under ``name``, grown when too small. Arrays taken from a
    workspace are valid until the next call that takes the same name: a
    function that uses one must not return them. Two threads may take
    arrays of different names at the same time.
    """

    #: buffers beyond this many bytes in total are not kept (freed after the call)
    LIMIT = 1 << 30

    def __init__(self):
        self._buffers = {}
        self._lock = threading.Lock()

    def array(self, name: str, shape, dtype=np.float64) -> np.ndarray:
        dtype = np.dtype(dtype)
        shape = tuple(int(x) for x in np.atleast_1d(shape)) if not isinstance(shape, tuple) else shape
        size = int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
        with self._lock:
            buf = self._buffers.get(name)
            if buf is None or buf.nbytes < size:
                buf = np.empty(max(size, 1), np.uint8)
                if sum(b.nbytes for k, b in self._buffers.items() if k != name) + buf.nbytes <= self.LIMIT:
                    self._buffers[name] = buf
        return buf[:size].view(dtype).reshape(shape)

    def clear(self) -> None:
        """Free every buffer."""
        with self._lock:
            self._buffers.clear()


def _mesh_arrays(vertices, faces, uvs=None):
    """``vertices (V, 3) float64``, ``faces (F, 3) int64`` in range and ``uvs (F, 3, 2)``, C-contiguous,
    or a TexfuseError naming the bad one (what every function here checks before a kernel sees them)."""
    from .mesh import _as_faces, _as_uvs, _as_vertices

    vertices = _as_vertices(vertices)
    faces = _as_faces(faces, len(vertices))
    return vertices, faces, (None if uvs is None else _as_uvs(uvs, len(faces)))


def _rows_of(array, n, width, name):
    """``array`` as C-contiguous (n, width) float64, or a TexfuseError."""
    from .errors import TexfuseError

    a = np.ascontiguousarray(array, dtype=np.bool_ if width == 0 else np.float64)
    if a.shape != ((n,) if width == 0 else (n, width)):
        raise TexfuseError(f"`{name}` (shape {a.shape}) must have shape ({n}{'' if width == 0 else f', {width}'})")
    return a


def scratch_array(workspace, name, shape, dtype=np.float64) -> np.ndarray:
    """``np.empty(shape, dtype)``, from ``workspace`` when one is given."""
    return np.empty(shape, dtype) if workspace is None else workspace.array(name, shape, dtype)


# ---------------------------------------------------------------------------
# normals

#: largest |coordinate| texfuse renders: squares of differences must stay finite in float64
MAX_COORDINATE = 1e150
#: largest |coordinate| (and UV) of a model: glTF stores them in float32 (``run``, ``map``, ``export_glb``)
MAX_MODEL_COORDINATE = float(np.finfo(np.float32).max)


def face_normals(vertices: np.ndarray, faces: np.ndarray, uvs: np.ndarray | None = None, workspace=None,
                 check: bool = True):
    """Cross products, unit face normals and the faces that can be drawn (SPEC section 9).

    Parameters
    ----------
    vertices : (V, 3) float64
    faces : (F, 3) int64, indices in range
    uvs : (F, 3, 2) float64 or None
        When given, faces with a non-finite UV are not drawable either.
    workspace : Workspace or None
        Where the outputs live (valid until its next use), else new arrays.
    check : bool
        Check shapes and index ranges (False only for arrays just checked).

    Returns
    -------
    cross : (F, 3) float64
        (b - a) x (c - a), 0 for faces that are not drawable.
    face_n : (F, 3) float64
        Unit normals (right-hand rule), 0 for faces that are not drawable.
    face_ok : (F,) bool
        Finite vertices and UVs and a non-zero area.
    n_bad : int
        Faces with non-finite vertices or UVs.
    """
    from ._kernels.geometry import face_normals_range
    from ._threads import in_parallel

    if check:
        vertices, faces, uvs = _mesh_arrays(vertices, faces, uvs)
    n = len(faces)
    uvs = np.zeros((0, 3, 2)) if uvs is None else uvs
    cross, face_n = scratch_array(workspace, "cross", (n, 3)), scratch_array(workspace, "face_n", (n, 3))
    face_ok, finite = scratch_array(workspace, "face_ok", n, np.bool_), scratch_array(workspace, "finite", n, np.bool_)
    in_parallel(face_normals_range, n, vertices, faces, uvs, cross, face_n, face_ok, finite, min_chunk=32768)
    return cross, face_n, face_ok, int(n - np.count_nonzero(finite))


def smooth_normals(vertices, faces, cross, face_n, face_ok, crease_angle: float = 180.0, workspace=None,
                   check: bool = True):
    """Smooth-shading normals: one row per distinct corner normal and the row of every corner.

    Vertices are welded by exact position (:func:`weld`), so UV seams do not
    crease the shading. With ``crease_angle >= 180`` every corner at a welded
    position takes the normalised sum of the area-weighted normals of all the
    drawable faces there (SPEC section 9): ``normals`` is then (V, 3), one
    row per vertex, and ``index`` is ``faces``. With a smaller angle, corner
    (f, k) sums only the faces whose normal is less than ``crease_angle``
    degrees from f's own, f always included, in face order (SPEC section 12):
    0 gives flat normals, 30 keeps a cube's faces flat and a sphere smooth.
    Where every pair of faces at a position is within the angle, that sum is
    the plain one, bit for bit: a mesh without creases gets exactly the
    normals of 180 (V rows, ``index`` is ``faces``); corners at a crease get
    rows of their own after the V vertex rows, shared where bit-identical.

    Parameters
    ----------
    vertices : (V, 3) float64
    faces : (F, 3) int64
    cross, face_n : (F, 3) float64
    face_ok : (F,) bool
        From :func:`face_normals`; other faces add nothing.
    crease_angle : float, degrees in 0..180
    workspace : Workspace or None
        Where the outputs live (valid until its next use), else new arrays.
    check : bool
        Check shapes and index ranges (False only for arrays just checked).

    Returns
    -------
    normals : (N, 3) float64
        Unit rows; 0 where no drawable face touches the position.
    index : (F, 3) int64
        The row of ``normals`` of every corner.
    """
    from ._kernels.geometry import (compact_rows_kernel, corner_lists_kernel, crease_range, flag_creases_range,
                                    plain_normals_kernel)
    from ._threads import in_parallel

    if check:
        from .params import RenderParams, check_value

        vertices, faces, _ = _mesh_arrays(vertices, faces)
        cross, face_n = (_rows_of(a, len(faces), 3, k) for a, k in ((cross, "cross"), (face_n, "face_n")))
        face_ok = _rows_of(face_ok, len(faces), 0, "face_ok")
        crease_angle = check_value(RenderParams, "crease_angle", crease_angle)
    group, n_groups = weld(vertices)
    # the plain sums over every welded position (SPEC section 7)
    acc = scratch_array(workspace, "acc", (n_groups, 3))
    acc[:] = 0.0
    length = scratch_array(workspace, "length", n_groups)
    vert_n = scratch_array(workspace, "vert_n", (len(vertices), 3))
    plain_normals_kernel(faces, group, cross, face_ok, acc, length, vert_n)
    if crease_angle >= 180.0:
        return vert_n, faces
    # the positions where faces may be more than the angle apart (all of a cube's, none of a sphere's)
    flag = scratch_array(workspace, "flag", n_groups, np.bool_)
    flag[:] = False
    cos_half = float(np.cos(np.radians(crease_angle) / 2.0))
    in_parallel(flag_creases_range, len(faces), faces, group, face_n, face_ok, acc, length, cos_half, flag,
                min_chunk=65536)
    if not flag.any():
        return vert_n, faces
    # there, each corner sums the faces within the angle of its own (rows from V on)
    start = scratch_array(workspace, "start", n_groups + 1, np.int64)
    items = scratch_array(workspace, "items", 3 * len(faces), np.int64)
    corner = scratch_array(workspace, "corner", 3 * len(faces), np.int64)
    corner_lists_kernel(faces, group, face_ok, flag, start, items, corner)
    n_listed = int(start[-1])
    base = len(vertices)
    normals = scratch_array(workspace, "normals", (base + n_listed, 3))
    normals[:base] = vert_n
    index = scratch_array(workspace, "index", (len(faces), 3), np.int64)
    index[:] = faces
    cos_limit = float(np.cos(np.radians(crease_angle)))
    in_parallel(crease_range, n_groups, start, items, corner, cross, face_n, cos_limit, base, normals,
                index.reshape(-1), min_chunk=4096)
    packed = scratch_array(workspace, "packed", (n_listed, 3))
    n = compact_rows_kernel(index.reshape(-1), base, normals, packed)  # the rows in use together
    normals[base:n] = packed[:n - base]
    return normals[:n], index


def corner_normals(vertices, faces, shading: str = "smooth", crease_angle: float = 30.0, own=None) -> np.ndarray:
    """The normal of every face corner as ``texfuse.render`` shades with it (and the exports write).

    Parameters
    ----------
    vertices : (V, 3) float64
    faces : (F, 3) int64, indices in range
    shading : {"smooth", "flat"}
        ``flat``: every corner takes its face's normal.
    crease_angle : float, degrees in 0..180
        For ``smooth`` (see :func:`smooth_normals`).
    own : (F, 3, 3) float or None
        The mesh's own corner normals: ``smooth`` uses them (made unit).

    Returns
    -------
    normals : (F, 3, 3) float64
        Unit vectors; 0 on corners of faces that are not drawn (no area,
        non-finite corners) and where the mesh's own normal is 0 or not finite.
    face_ok : (F,) bool
        The faces that are drawn.
    """
    from .mesh import _as_normals
    from .params import RenderParams

    vertices, faces, _ = _mesh_arrays(vertices, faces)
    p = RenderParams(shading=shading, crease_angle=crease_angle)
    own = None if own is None else _as_normals(own, len(faces))
    cross, face_n, face_ok, _ = face_normals(vertices, faces, check=False)
    shading, crease_angle = p.shading, p.crease_angle
    if shading == "flat":
        out = np.repeat(face_n[:, None, :], 3, axis=1)
    elif own is not None:
        out = unit_rows(own)
    else:
        normals, index = smooth_normals(vertices, faces, cross, face_n, face_ok, crease_angle, check=False)
        out = normals[index]
    out[~face_ok] = 0.0
    return out, face_ok


def unit_rows(vectors) -> np.ndarray:
    """``vectors (..., 3)`` divided by their length; 0 where the length is 0 or not finite."""
    v = np.asarray(vectors, dtype=np.float64)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        length = np.linalg.norm(v, axis=-1, keepdims=True)
        return np.where((length > 0) & np.isfinite(length), v / length, 0.0)


# ---------------------------------------------------------------------------
# checks

def face_checks(vertices: np.ndarray, faces: np.ndarray):
    """:func:`face_geometry`'s arrays, the welded faces, and which faces the chart stage can use.

    A face is skipped when a corner is not finite (``non_finite``), when it has
    no area (``zero_area``) or when it repeats an earlier face on the same
    welded positions, in any corner order (``duplicate``). ``vertices``
    (V, 3) float64 and ``faces`` (F, 3) int64 are C-contiguous and in range.

    Returns
    -------
    corners, cross, area : as :func:`face_geometry`
    welded : (F, 3) int64
        The faces on welded positions (all non-finite vertices weld into one id of their own).
    valid : (F,) bool
    counts : dict
        ``{"non_finite": n, "zero_area": n, "duplicate": n}``.
    """
    from ._kernels.charts import repeated_faces

    # welded first: on a first run the compile-ahead process (texfuse._ahead) soon needs weld's kernel too
    welded = weld(np.where(np.isfinite(vertices), vertices, np.inf))[0][faces] if len(faces) else faces.copy()
    corners, cross, area, non_finite, zero_area = face_geometry(vertices, faces)
    ok = ~(non_finite | zero_area)
    duplicate = np.zeros(len(faces), dtype=bool)
    if ok.any():
        n_ids = int(welded.max()) + 1
        repeated_faces(np.ascontiguousarray(welded, dtype=np.int64), np.flatnonzero(ok).astype(np.int64), n_ids,
                       np.empty(n_ids + 1, dtype=np.int64), duplicate)
    counts = {"non_finite": int(non_finite.sum()), "zero_area": int(zero_area.sum()),
              "duplicate": int(duplicate.sum())}
    return corners, cross, area, welded, ok & ~duplicate, counts


def usable_faces(vertices, faces) -> tuple[np.ndarray, dict]:
    """Which faces the chart stage can use, and why the others cannot (cheap: no charts made).

    The skips of :func:`face_checks`, as ``texfuse.charts`` counts them.
    Call it before fusion to refuse a mesh with no usable face at once.

    Parameters
    ----------
    vertices : (V, 3) float
    faces : (F, 3) int, indices in 0..V-1

    Returns
    -------
    ok : (F,) bool
    counts : dict
        ``{"non_finite": n, "zero_area": n, "duplicate": n}``.

    Raises
    ------
    TexfuseError
        Shapes that are not (V, 3) and (F, 3), or indices out of range.
    """
    *_, valid, counts = face_checks(*_mesh_arrays(vertices, faces)[:2])
    return valid, counts


def check_vector(value, name: str, n: int = 3) -> np.ndarray:
    """``value`` as (n,) finite float64, or a TexfuseError naming ``name`` (e.g. "camera `eye`")."""
    from .errors import TexfuseError
    from .params import show

    try:
        v = np.array(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise TexfuseError(f"{name} must be {n} numbers, got {show(value)}") from None
    if v.shape != (n,) or not np.all(np.isfinite(v)):
        raise TexfuseError(f"{name} must be {n} finite numbers, got {show(value)}")
    return v
