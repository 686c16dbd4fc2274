"""UV projections (SPEC stage 6): box, spherical and cylindrical, per face corner.

``mapping="uv"`` maps the whole fused texture through one of them (or the
mesh's own UVs), and the segment mapping box-projects the charts that get no
segment into the atlas's tile 0. UVs follow SPEC section 9: per corner,
(F, 3, 2), origin at the bottom-left of the texture.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import TexfuseError


def compact_ids(values: np.ndarray):
    """The distinct values of non-negative ints ``values (N,)``, sorted, and each value's index among them.

    ``np.unique(values, return_inverse=True)`` in O(N + max) instead of a sort.
    """
    present = np.zeros(int(values.max()) + 1 if len(values) else 0, dtype=bool)
    present[values] = True
    remap = np.cumsum(present) - 1
    return np.flatnonzero(present), remap[values]


def group_bounds(group: np.ndarray, values: np.ndarray, count: int):
    """(count, k) minima and maxima of ``values (N, m, k)`` over the rows of each group and the m axis.

    Groups without a row get +inf and -inf.
    """
    from ._kernels.mapping import group_bounds as group_bounds_kernel

    lo = np.full((count, values.shape[2]), np.inf)
    hi = np.full((count, values.shape[2]), -np.inf)
    group_bounds_kernel(np.ascontiguousarray(group, dtype=np.int64), np.ascontiguousarray(values, dtype=np.float64),
                        lo, hi)
    return lo, hi


def corner_bounds(corners: np.ndarray):
    """(3,) minima and maxima of triangle ``corners (N, 3, 3)`` over all corners (+inf and -inf for none)."""
    from ._kernels.mapping import point_bounds

    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    point_bounds(np.asarray(corners, dtype=np.float64), lo, hi)
    return lo, hi


def box_frame(corners: np.ndarray, h: int, w: int):
    """Origin (3,) and texels per world unit that fit the bounding box of ``corners`` into an h x w tile."""
    lo, hi = corner_bounds(corners)
    extent = float(np.max(hi - lo))
    return lo, min(h, w) / max(extent, 1e-300)


def box_texels(corners: np.ndarray, normal: np.ndarray, lo: np.ndarray, scale: float, offset=None) -> np.ndarray:
    """Box projection: (N, 3, 2) texel coordinates (x right, y up) of triangle ``corners (N, 3, 3)``.

    Each face (or chart, through ``normal (N, 3)``) is projected along the
    main axis of its normal, keeping the projected triangles counter-clockwise
    seen from the front: +x (y, z), -x (z, y), +y (z, x), -y (x, z), +z (x, y),
    -z (y, x) (the first of equal largest components is the main axis); world
    coordinates are taken from ``lo (3,)``, multiplied by ``scale`` texels
    per world unit, and moved by ``offset (2,)`` when given.
    """
    from ._kernels.mapping import box_texels as box_texels_kernel

    out = np.empty((len(corners), 3, 2))
    use_offset = offset is not None
    box_texels_kernel(np.asarray(corners, dtype=np.float64), np.asarray(normal, dtype=np.float64),
                      np.asarray(lo, dtype=np.float64), float(scale),
                      np.asarray(offset if use_offset else (0.0, 0.0), dtype=np.float64), use_offset, out)
    return out


@dataclass
class CoverProjection:
    """Box projection at one scale, each chart kept inside an h x w texture (see :func:`cover_projection`).

    Attributes
    ----------
    centre : (3,) float64
        The world point put on the texture's centre.
    scale : float
        World units per texel side.
    size : (2,) float64
        Texture width and height.
    chart : (K,) int64
        The charts, sorted.
    lo, moved_lo : (K, 2) float64
        Each chart's lower-left texel corner before and after it was moved inside.
    shrink : (K,) float64
        1, or the factor that shrinks a chart larger than the texture to fit.
    """

    centre: np.ndarray
    scale: float
    size: np.ndarray
    chart: np.ndarray
    lo: np.ndarray
    moved_lo: np.ndarray
    shrink: np.ndarray

    @property
    def fitted(self) -> np.ndarray:
        """(k,) int64: the charts that had to be shrunk."""
        return self.chart[self.shrink < 1.0].astype(np.int64)

    def texels(self, corners, normal, chart) -> np.ndarray:
        """(N, 3, 2) texels (x right, y up) of ``corners (N, 3, 3)`` projected as chart ``chart (N,)``
        (one of ``self.chart``) is, along ``normal (N, 3)``; any points, not only the chart's own."""
        from ._kernels.mapping import move_groups

        k = np.searchsorted(self.chart, chart).astype(np.int64)
        tex = box_texels(corners, normal, self.centre, 1.0 / self.scale, 0.5 * self.size)
        move_groups(tex, k, self.lo, self.moved_lo, self.shrink)
        return tex


def cover_projection(corners, normal, chart, scale, h, w, texels=False):
    """Box projection at one scale, each chart kept inside an h x w texture.

    Every face is projected along the main axis of ``normal`` (its chart's
    mean normal), ``scale`` world units per texel, the centre of the
    bounding box of all ``corners`` on the texture's centre: charts that
    share a projection axis are continuous across their common edges. A
    chart that then reaches outside the texture is moved inside it, along
    each axis by whole texture sizes when that is enough, else (a chart
    across the texture's edge) as little as possible; a chart larger than
    the texture at this scale is shrunk to fit, about its lower-left corner.

    Parameters
    ----------
    corners : (N, 3, 3) float64
    normal : (N, 3) float64
        Each face's projection direction.
    chart : (N,) int64
        Each face's chart, any non-negative ids.
    scale : float
        World units per texel side (the texel scale), > 0.
    h, w : int
        The texture's size.

    texels : bool
        Also return the faces' texels.

    Returns
    -------
    CoverProjection
        ``.texels(corners, normal, chart)`` gives the faces' texels, in
        [0, w] x [0, h] (x right, y up).
    texels : (N, 3, 2) float64
        Those of ``corners``, when ``texels``.
    """
    from ._kernels.mapping import move_groups

    low, high = corner_bounds(corners)
    centre = 0.5 * (low + high)
    size = np.array([w, h], dtype=np.float64)
    tex = box_texels(corners, normal, centre, 1.0 / scale, 0.5 * size)
    ids, inverse = compact_ids(chart)
    lo, hi = group_bounds(inverse, tex, len(ids))
    extent = hi - lo
    # per axis: inside already, unchanged (so neighbours stay continuous); else moved by whole texture
    # sizes when that brings it inside; else (across the texture's edge) moved as little as fits
    whole = lo - np.floor(lo / size) * size
    moved_lo = np.where((lo >= 0) & (hi <= size), lo,
                        np.where(whole + extent <= size, whole, np.clip(lo, 0.0, np.maximum(size - extent, 0.0))))
    shrink = np.minimum(1.0, np.min(size / np.maximum(extent, 1e-300), axis=1))
    projection = CoverProjection(centre=centre, scale=float(scale), size=size, chart=ids.astype(np.int64), lo=lo,
                                 moved_lo=moved_lo, shrink=shrink)
    if not texels:
        return projection
    move_groups(tex, inverse, lo, moved_lo, shrink)
    return projection, tex


def cover_texels(corners, normal, chart, scale, h, w):
    """:func:`cover_projection` applied to its own faces: (N, 3, 2) texels in [0, w] x [0, h], and
    the (K,) int64 charts that had to be shrunk."""
    projection = cover_projection(corners, normal, chart, scale, h, w)
    tex = projection.texels(corners, normal, chart)
    return np.clip(tex, 0.0, projection.size), projection.fitted


def spherical_uvs(corners: np.ndarray, centre: np.ndarray, cylindrical: bool = False, z_range=None) -> np.ndarray:
    """Spherical (or cylindrical) projection about the z axis through ``centre``, seam split.

    Returns (N, 3, 2) UVs; u = atan2(y, x) / 2 pi + 0.5 in [0, 1 + overshoot):
    a face that crosses the seam has its low corners moved up by 1, so no
    face zigzags across the texture; a corner on the axis (a pole) takes the
    mean u of the face's other corners.
    """
    d = corners - centre
    u = np.arctan2(d[..., 1], d[..., 0]) / (2 * np.pi) + 0.5
    r = np.linalg.norm(d, axis=2)
    if cylindrical:
        z0, z1 = z_range
        v = (corners[..., 2] - z0) / max(z1 - z0, 1e-300)
    else:
        v = 0.5 + np.arcsin(np.clip(d[..., 2] / np.maximum(r, 1e-300), -1, 1)) / np.pi
    radial = np.hypot(d[..., 0], d[..., 1])
    pole = radial <= 1e-9 * np.maximum(r, 1e-300)
    cross = (u.max(axis=1) - u.min(axis=1)) > 0.5
    u = np.where(cross[:, None] & (u < 0.5), u + 1.0, u)
    if pole.any():
        others = np.where(pole, 0.0, u)
        n_other = np.maximum((~pole).sum(axis=1, keepdims=True), 1)
        u = np.where(pole, others.sum(axis=1, keepdims=True) / n_other, u)
    return np.stack([u, v], axis=2)


def resolve_projection(projection: str, mesh) -> str:
    """The projection ``mapping="uv"`` uses: ``"auto"`` is ``"mesh"`` when the mesh has UVs, else ``"box"``.

    Raises
    ------
    TexfuseError
        ``projection="mesh"`` on a mesh without UVs of its own.
    """
    if projection not in ("auto", "mesh"):
        return projection
    if mesh.uvs is not None:
        return "mesh"
    if projection == "mesh":
        raise TexfuseError(f"`projection` 'mesh': mesh {mesh.name!r} has no UVs of its own")
    return "box"


def projected_uvs(corners: np.ndarray, projection: str, h: int, w: int):
    """UVs of triangle ``corners (N, 3, 3)`` on one h x w texture by a projection.

    Parameters
    ----------
    corners : (N, 3, 3) float64
    projection : {"box", "spherical", "cylindrical"}
        Box: each face along the main axis of its normal, the bounding box
        of all corners fitted into the texture. Spherical and cylindrical:
        about the z axis through the bounding-box centre, the seam split.
    h, w : int
        The texture's size.

    Returns
    -------
    uvs : (N, 3, 2) float64
        Into the texture widened by ``extra`` columns.
    extra : int
        Columns of the texture's left edge to append on its right (0 for
        box): faces across a spherical or cylindrical seam reach u > 1, and
        with these wrapped columns they sample the right texels under clamp.
    """
    if projection == "box":
        lo, scale = box_frame(corners, h, w)
        normal = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
        tex = box_texels(corners, normal, lo, scale)
        return tex / np.array([w, h], dtype=np.float64), 0
    flat = corners.reshape(-1, 3)
    lo, hi = flat.min(axis=0), flat.max(axis=0)
    uvs = spherical_uvs(corners, 0.5 * (lo + hi), cylindrical=projection == "cylindrical", z_range=(lo[2], hi[2]))
    # faces across the seam reach u > 1: append that many wrapped columns
    over = float(uvs[..., 0].max()) - 1.0
    extra = int(np.ceil(max(over, 0.0) * w)) + 2 if over > 0 else 0
    if extra:
        extra = min(extra, w)
        uvs = uvs * np.array([w / (w + extra), 1.0])
    return uvs, extra
