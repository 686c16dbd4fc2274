"""The texture atlas of the segment mapping (SPEC stage 6, paper Fig. 8).

Tile 0 is the whole fused texture (the background). Every matched segment
gets a tile: the window of the fused texture that holds the segment's
bounding box and the chart footprint laid onto it. The steps:

1. :func:`lay_footprints`: each matched chart's footprint, scaled by 1/s and
   rotated onto its segment's principal axis, in image coordinates;
2. :func:`tile_windows` and :func:`pack_tiles`: the tiles' source windows and
   their places in the atlas, together an :class:`AtlasLayout`
   (:func:`layout_atlas`);
3. :func:`fill_atlas`: the atlas texels, padding included;
4. :func:`atlas_uvs`: every face corner's UV, matched faces in their tiles,
   the others box-projected into tile 0 at the cover scale.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from .errors import TexfuseError
from .projections import cover_projection

log = logging.getLogger("texfuse")

#: a larger atlas is refused (about 800 MB of RGB texels)
MAX_ATLAS_TEXELS = 2**28
#: a larger atlas is logged as a warning
LARGE_ATLAS_TEXELS = 64 * 1024 * 1024

#: columns of ``AtlasLayout.tiles`` (and ``MappingReport.tiles``)
TILE_FIELDS = ("segment", "chart", "atlas_row", "atlas_col", "height", "width", "source_row", "source_col")


@dataclass
class AtlasLayout:
    """Where every tile of the atlas comes from and where it goes.

    Attributes
    ----------
    window : (T, 4) int64
        Each tile's source window in the fused texture: row and column of
        its top-left texel (may lie outside the image), height, width.
        Tile 0 is the whole fused texture.
    dest : (T, 2) int64
        Atlas row and column of each tile's top-left texel (padding excluded).
    shape : (int, int)
        Height and width of the atlas.
    pad : int
        Texels of padding around each tile.
    tile_segment, tile_chart : (T,) int64
        The segment and chart of each tile, -1 for tile 0.
    face_tile : (N,) int64
        The tile of each of the N laid-out faces, 0 for a face of an
        unmatched chart.
    x, y : (N1, 3) float64
        Image coordinates (x right, y down) of the corners of the faces on
        tiles 1.. (``face_tile > 0``, in face order), from :func:`lay_footprints`.
    """

    window: np.ndarray
    dest: np.ndarray
    shape: tuple
    pad: int
    tile_segment: np.ndarray
    tile_chart: np.ndarray
    face_tile: np.ndarray
    x: np.ndarray
    y: np.ndarray

    @property
    def count(self) -> int:
        """Number of tiles T, tile 0 included."""
        return int(self.window.shape[0])

    @property
    def tiles(self) -> np.ndarray:
        """(T, 8) int64, one row per tile with the columns of ``TILE_FIELDS``."""
        return np.column_stack([self.tile_segment, self.tile_chart, self.dest, self.window[:, 2:],
                                self.window[:, :2]])


def lay_footprints(chart_set, segs, corners, chart, seg, s):
    """Continuous image coordinates of matched faces' corners laid onto their segments.

    The chart footprint (corners in the chart's (e1, e2) frame about its
    origin) is divided by the texel scale, rotated so that e1 follows the
    segment's principal axis (counter-clockwise with v up) and moved onto
    the segment's centroid.

    Parameters
    ----------
    chart_set : Charts
    segs : Segments
    corners : (N, 3, 3) float64
        Corners of the matched faces.
    chart, seg : (N,) int64
        Each face's chart and the segment matched to it.
    s : float
        Texel scale.

    Returns
    -------
    x, y : (N, 3) float64
        Image coordinates, x to the right and y down, pixel (i, j)
        covering [j, j + 1) x [i, i + 1).
    """
    ab = chart_set.footprint(corners.reshape(-1, 3), np.repeat(chart, 3)).reshape(-1, 3, 2) / s
    theta = segs.angle[seg][:, None]
    cos, sin = np.cos(theta), np.sin(theta)
    right = ab[..., 0] * cos - ab[..., 1] * sin
    up = ab[..., 0] * sin + ab[..., 1] * cos
    return segs.centroid[seg, 0][:, None] + right, segs.centroid[seg, 1][:, None] - up


def tile_windows(bbox, tile, x, y, image_shape):
    """Source windows of the tiles: tile 0 the whole image, then each segment's bounding box
    united with the bounding box of the footprint laid onto it.

    Parameters
    ----------
    bbox : (T - 1, 4) int64
        Bounding boxes (row0, col0, row1, col1) of the segments of tiles 1..T-1.
    tile : (N,) int64
        Tile (1..T-1) of each laid face.
    x, y : (N, 3) float64
        Laid corners, from :func:`lay_footprints`.
    image_shape : (int, int)

    Returns
    -------
    (T, 4) int64
        Row and column of each window's top-left texel (may lie outside the
        image), height, width.
    """
    n_tiles = len(bbox) + 1
    window = np.zeros((n_tiles, 4), dtype=np.int64)
    window[0] = (0, 0, image_shape[0], image_shape[1])
    if n_tiles == 1:
        return window
    lo = np.full((n_tiles, 2), np.inf)
    hi = np.full((n_tiles, 2), -np.inf)
    np.minimum.at(lo, tile, np.stack([y.min(axis=1), x.min(axis=1)], axis=1))
    np.maximum.at(hi, tile, np.stack([y.max(axis=1), x.max(axis=1)], axis=1))
    top_left = np.minimum(bbox[:, :2], np.floor(lo[1:])).astype(np.int64)
    bottom_right = np.maximum(bbox[:, 2:], np.ceil(hi[1:])).astype(np.int64)
    window[1:, :2] = top_left
    window[1:, 2:] = bottom_right - top_left
    return window


def pack_tiles(window, pad):
    """Shelf-pack the padded tiles: tile 0 first, then the others tallest first.

    The atlas is as wide as the widest padded tile or the square root of
    the total padded area, whichever is larger.

    Parameters
    ----------
    window : (T, 4) int64
        From :func:`tile_windows`; columns 2 and 3 are the tile sizes.
    pad : int

    Returns
    -------
    dest : (T, 2) int64
        Atlas row and column of each tile's top-left texel (padding excluded).
    atlas_shape : (int, int)
    """
    from ._kernels.mapping import shelf_pack

    ph, pw = window[:, 2] + 2 * pad, window[:, 3] + 2 * pad
    order = np.concatenate([[0], 1 + np.argsort(-ph[1:], kind="stable")]).astype(np.int64)
    atlas_w = int(max(pw.max(), np.ceil(np.sqrt(float((ph * pw).sum())))))
    placed = np.zeros((len(window), 2), dtype=np.int64)
    atlas_h = int(shelf_pack(ph[order], pw[order], atlas_w, placed))
    dest = np.zeros_like(placed)
    dest[order] = placed + pad
    return dest, (atlas_h, atlas_w)


def layout_atlas(chart_set, segs, matching, corners, face_chart, image_shape, pad) -> AtlasLayout:
    """Lay the matched charts onto their segments and pack the tiles (steps 1-2 of the module).

    Parameters
    ----------
    chart_set : Charts
    segs : Segments
    matching : Matching
        From :func:`texfuse.matching.match_charts`; tile k (1..) shows pair k - 1.
    corners : (N, 3, 3) float64
        Corners of the faces to lay out (the mesh's valid faces).
    face_chart : (N,) int64
        Their charts.
    image_shape : (int, int)
        Height and width of the fused texture.
    pad : int
        Texels of padding around each tile.

    Returns
    -------
    AtlasLayout

    Raises
    ------
    TexfuseError
        An atlas of more than ``MAX_ATLAS_TEXELS`` texels.
    """
    seg_i, chart_j = matching.segment, matching.chart
    tile_of_chart = np.zeros(chart_set.count, dtype=np.int64)     # 0: not matched
    tile_of_chart[chart_j] = np.arange(1, len(chart_j) + 1)
    face_tile = tile_of_chart[face_chart]
    on = face_tile > 0
    tile_segment = np.concatenate([[-1], seg_i]).astype(np.int64)
    x, y = lay_footprints(chart_set, segs, corners[on], face_chart[on], tile_segment[face_tile[on]],
                          matching.texel_scale)
    window = tile_windows(segs.bbox[seg_i], face_tile[on], x, y, image_shape)
    dest, (atlas_h, atlas_w) = pack_tiles(window, pad)
    if atlas_h * atlas_w > MAX_ATLAS_TEXELS:
        raise TexfuseError(f"the atlas would be {atlas_h} x {atlas_w} texels (more than {MAX_ATLAS_TEXELS}); "
                           f"use a smaller `tol`, another `texel_scale` or mapping='uv'")
    if atlas_h * atlas_w > LARGE_ATLAS_TEXELS:
        log.warning("atlas is %d x %d texels; a smaller tol or another texel_scale makes it smaller",
                    atlas_h, atlas_w)
    return AtlasLayout(window=window, dest=dest, shape=(atlas_h, atlas_w), pad=pad, tile_segment=tile_segment,
                       tile_chart=np.concatenate([[-1], chart_j]).astype(np.int64), face_tile=face_tile, x=x, y=y)


def fill_atlas(fused, labels, layout: AtlasLayout, outside_color=None, pad_from_texture=False) -> np.ndarray:
    """The atlas texels: every tile's window of the fused texture, padding included (step 3).

    Parameters
    ----------
    fused : (H, W, 3) uint8
    labels : (H, W) int32
    layout : AtlasLayout
    outside_color : (3,) uint8 or None
        None: a tile's texels around its segment come from the fused
        texture (clamped at the image border). A colour: texels of tiles
        1.. outside their segment's mask get it.
    pad_from_texture : bool
        False: the padding repeats each tile's edge texels (SPEC, v0.1).
        True: it continues the fused texture around the tile's window, so
        that bilinear sampling at a footprint on the window's edge reads
        the texture's real neighbours.

    Returns
    -------
    (Ha, Wa, 3) uint8
    """
    from ._kernels.mapping import fill_atlas as fill_atlas_kernel
    from ._threads import in_parallel

    atlas = np.zeros((*layout.shape, 3), dtype=np.uint8)
    use_outside = outside_color is not None
    outside = outside_color if use_outside else np.zeros(3, np.uint8)
    in_parallel(fill_atlas_kernel, layout.count, fused, labels, layout.window, layout.dest, layout.tile_segment,
                outside, use_outside, layout.pad, bool(pad_from_texture), atlas)
    return atlas


def seam_edges(chart_set, segs, layout: AtlasLayout, corners, face_ids, cover, image_shape, s):
    """The border edges of the tiles' charts and the neighbours' mappings across them.

    Parameters
    ----------
    chart_set : Charts
    segs : Segments
    layout : AtlasLayout
    corners : (N, 3, 3) float64
        The laid-out faces' corners.
    face_ids : (N,) int64
        Their indices in the mesh.
    cover : CoverProjection or None
        The mapping of the unmatched charts (tile 0).
    image_shape : (int, int)
    s : float
        The texel scale of the tiles.

    Returns
    -------
    tile : (E,) int64
        The tile whose chart the edge bounds.
    edges : (E, 6) float64
        The edge's ends and the face's third corner, laid (image coordinates).
    affine : (E, 2, 3) float64
        Laid point of the tile -> image point of the fused texture where the
        chart across the edge maps it (its footprint laid onto its segment,
        or its cover projection in tile 0), from the face's three corners,
        so exact along the edge.
    share : (E,) float64
        0.5 when the chart across has a tile of its own (it blends its side
        too), 1 when it is in tile 0.
    """
    from .charts import chart_borders

    h = image_shape[0]
    f, k, g = chart_borders(chart_set)
    pos = np.full(len(chart_set.face_chart), -1, dtype=np.int64)
    pos[face_ids] = np.arange(len(face_ids))
    f, g = pos[f], pos[g]
    keep = (f >= 0) & (g >= 0) & (layout.face_tile[np.maximum(f, 0)] > 0)
    f, k, g = f[keep], k[keep], g[keep]
    on_index = np.cumsum(layout.face_tile > 0) - 1
    lx, ly = layout.x[on_index[f]], layout.y[on_index[f]]          # (E, 3) laid corners of face f
    n = np.arange(len(f))
    ends = [(k + d) % 3 for d in range(3)]
    edges = np.stack([lx[n, ends[0]], ly[n, ends[0]], lx[n, ends[1]], ly[n, ends[1]],
                      lx[n, ends[2]], ly[n, ends[2]]], axis=1)
    other = chart_set.face_chart[face_ids][g]                     # the chart across each edge
    other_tile = layout.face_tile[g]
    src = np.zeros((len(f), 3, 2))
    mine = other_tile > 0
    if mine.any():
        sx, sy = lay_footprints(chart_set, segs, corners[f[mine]], other[mine],
                                layout.tile_segment[other_tile[mine]], s)
        src[mine, :, 0], src[mine, :, 1] = sx, sy
    if (~mine).any():
        bt = cover.texels(corners[f[~mine]], chart_set.normal[other[~mine]], other[~mine])
        src[~mine, :, 0], src[~mine, :, 1] = bt[..., 0], h - bt[..., 1]
    # affine from the face's laid corners (rows x, y, 1) to the neighbour's image points
    a = np.stack([lx, ly, np.ones_like(lx)], axis=2)               # (E, 3, 3)
    det = np.linalg.det(a)
    ok = np.abs(det) > 1e-9
    affine = np.zeros((len(f), 2, 3))
    if ok.any():
        affine[ok] = np.linalg.solve(a[ok], src[ok]).transpose(0, 2, 1)
    share = np.where(mine, 0.5, 1.0)
    tile = layout.face_tile[f]
    return tile[ok], edges[ok], affine[ok], share[ok]


def blend_seams(atlas, fused, layout: AtlasLayout, tile, edges, affine, share, band) -> None:
    """Blend every tile's texels near its chart's border with the texture across it, in place.

    Within ``band`` texels of a border edge, a texel mixes in the fused
    texture where the neighbouring chart's mapping (extended across the
    edge) puts it, half and half at the edge when the neighbour blends its
    side too, all of it when the neighbour lies in tile 0: the colour is
    continuous across the border, and fades to each chart's own texture
    over ``band`` texels. Tile 0 (the fused texture, shared by every
    unmatched chart) is left as it is.

    Parameters
    ----------
    atlas : (Ha, Wa, 3) uint8
        From :func:`fill_atlas`; modified.
    fused : (H, W, 3) uint8
    layout : AtlasLayout
    tile, edges, affine, share
        From :func:`seam_edges`.
    band : float
        Texels, > 0.
    """
    from ._kernels.mapping import blend_seams as blend_seams_kernel
    from ._threads import in_parallel

    if len(tile) == 0:
        return
    order = np.argsort(tile, kind="stable")
    edge_ptr = np.zeros(layout.count + 1, dtype=np.int64)
    np.cumsum(np.bincount(tile, minlength=layout.count), out=edge_ptr[1:])
    in_parallel(blend_seams_kernel, layout.count, edge_ptr, np.ascontiguousarray(edges[order]),
                np.ascontiguousarray(affine[order]), np.ascontiguousarray(share[order]), layout.window,
                layout.dest, layout.pad, float(band), fused, atlas)


def atlas_uvs(layout: AtlasLayout, corners, face_chart, chart_normal, image_shape, cover_scale):
    """UVs into the atlas of the laid-out faces (step 4).

    Faces on tiles 1.. get their laid corners moved into their tile. The
    others get the fused texture (tile 0) at the cover scale: box-projected
    along the main axis of their chart's mean normal ``chart_normal (N, 3)``,
    ``cover_scale`` world units per texel, each chart kept inside the tile
    (:func:`texfuse.projections.cover_texels`). v is up (SPEC 9).

    Parameters
    ----------
    layout : AtlasLayout
    corners : (N, 3, 3) float64
    face_chart : (N,) int64
    chart_normal : (N, 3) float64
        The mean normal of each face's chart.
    image_shape : (int, int)
        Height and width of the fused texture (tile 0).
    cover_scale : float

    Returns
    -------
    uvs : (N, 3, 2) float64
    cover : CoverProjection or None
        The mapping of the unmatched charts (None when every chart is
        matched); ``cover.fitted`` are those larger than the fused texture
        at the cover scale, shrunk to fit (so shown at a coarser scale).
    """
    h, w = image_shape
    atlas_h, atlas_w = layout.shape
    dest, window = layout.dest, layout.window
    on = layout.face_tile > 0
    # atlas texel coordinates (x right, y down), then (u, v) with v up
    tex = np.zeros((len(corners), 3, 2))
    t = layout.face_tile[on][:, None]
    tex[on, :, 0] = dest[t, 1] + layout.x - window[t, 1]
    tex[on, :, 1] = dest[t, 0] + layout.y - window[t, 0]
    off = ~on
    cover = None
    if off.any():
        cover = cover_projection(corners[off], chart_normal[off], face_chart[off], cover_scale, h, w)
        bt = np.clip(cover.texels(corners[off], chart_normal[off], face_chart[off]), 0.0, cover.size)
        tex[off, :, 0] = dest[0, 1] + bt[..., 0]
        tex[off, :, 1] = dest[0, 0] + h - bt[..., 1]
    uvs = np.empty_like(tex)
    uvs[..., 0] = tex[..., 0] / atlas_w
    uvs[..., 1] = 1.0 - tex[..., 1] / atlas_h
    return uvs, cover
