"""The texture atlas of the segment mapping (SPEC stage 6, paper Fig. 8).

Tile 0 is the whole fused texture (the background). Every matched segment
gets a tile: the window of the fused texture that holds the segment's
bounding box and the chart footprint laid onto it. The charts with no
segment get the fused texture at the cover scale (box projection): in tile
0, or, when seams are blended, in "cover tiles" of their own, one per island
of neighbouring unmatched charts that share a projection axis. The steps:

1. :func:`lay_footprints`: each matched chart's footprint, scaled by 1/s and
   rotated onto its segment's principal axis, in image coordinates;
   :func:`cover_islands` and :func:`texfuse.projections.cover_projection`:
   the other charts' box projection;
2. :func:`tile_windows` and :func:`pack_tiles`: the tiles' source windows and
   their places in the atlas, together an :class:`AtlasLayout`
   (:func:`layout_atlas`);
3. :func:`fill_atlas`: the atlas texels, padding included;
   :func:`seam_edges` and :func:`blend_seams`: the texels along chart borders;
4. :func:`atlas_uvs`: every face corner's UV.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from .errors import TexfuseError
from .projections import CoverProjection, compact_ids, cover_projection, group_bounds

log = logging.getLogger("texfuse")

#: a larger atlas is refused (about 800 MB of RGB texels)
MAX_ATLAS_TEXELS = 2**28
#: a larger atlas is logged as a warning
LARGE_ATLAS_TEXELS = 64 * 1024 * 1024

#: cover tiles hold the faces of one island whose centroids fall in one cell of this many texels
COVER_CELL = 256

#: the bounding box of no segment (for :func:`tile_windows`)
NO_BOX = (2**40, 2**40, -(2**40), -(2**40))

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
        Tile 0 is the whole fused texture, or empty (0 x 0) when no face
        uses it.
    dest : (T, 2) int64
        Atlas row and column of each tile's top-left texel (padding excluded).
    shape : (int, int)
        Height and width of the atlas.
    pad : int
        Texels of padding around each tile.
    tile_segment, tile_chart : (T,) int64
        The segment and chart of each tile: -1 and -1 for tile 0; for a
        cover tile, -1 and the lowest chart among its faces.
    face_tile : (N,) int64
        The tile of each of the N laid-out faces, 0 for a face in tile 0.
    x, y : (N1, 3) float64
        Image coordinates (x right, y down) of the corners of the faces on
        tiles 1.. (``face_tile > 0``, in face order): laid footprints
        (:func:`lay_footprints`) or cover projections.
    cover : CoverProjection or None
        The box projection at the cover scale of the unmatched charts (None
        when every chart is matched), by ``chart_group``.
    chart_group : (C,) int64
        The projection group of every chart: its island (cover tiles) or the
        chart itself (tile 0); -1 for a matched chart.
    cover_tiles : int
        Number of cover tiles (the last ones).
    tile_group, tile_cell : (T,) int64, (T, 2) int64
        For a cover tile, its group (``chart_group``) and its cell (row,
        column of ``COVER_CELL``-texel cells of the fused texture); -1
        otherwise.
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
    cover: CoverProjection | None = None
    chart_group: np.ndarray | None = None
    cover_tiles: int = 0
    tile_group: np.ndarray | None = None
    tile_cell: np.ndarray | None = None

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
    from ._kernels.mapping import lay_onto

    ab = chart_set.footprint(corners.reshape(-1, 3), np.repeat(chart, 3)).reshape(-1, 3, 2)
    theta = segs.angle[seg][:, None]
    x, y = np.empty((len(corners), 3)), np.empty((len(corners), 3))
    lay_onto(ab, float(s), np.cos(theta)[:, 0], np.sin(theta)[:, 0], np.ascontiguousarray(segs.centroid[seg]), x, y)
    return x, y


def tile_windows(bbox, tile, x, y, image_shape):
    """Source windows of the tiles: tile 0 the whole image, then each segment's bounding box
    united with the bounding box of the footprint laid onto it.

    Parameters
    ----------
    bbox : (T - 1, 4) int64
        Bounding boxes (row0, col0, row1, col1) of the segments of tiles
        1..T-1 (``NO_BOX`` for a tile with no segment).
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
    lo, hi = group_bounds(tile, np.stack([y, x], axis=2), n_tiles)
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

    empty = (window[:, 2] == 0) | (window[:, 3] == 0)             # an empty tile takes no room
    ph = np.where(empty, 0, window[:, 2] + 2 * pad)
    pw = np.where(empty, 0, window[:, 3] + 2 * pad)
    order = np.concatenate([[0], 1 + np.argsort(-ph[1:], kind="stable")]).astype(np.int64)
    atlas_w = int(max(pw.max(), np.ceil(np.sqrt(float((ph * pw).sum())))))
    placed = np.zeros((len(window), 2), dtype=np.int64)
    atlas_h = int(shelf_pack(ph[order], pw[order], atlas_w, placed))
    dest = np.zeros_like(placed)
    dest[order] = placed + pad
    return dest, (atlas_h, atlas_w)


def cover_islands(chart_set, matched, borders) -> np.ndarray:
    """(C,) int64: the island of every unmatched chart, -1 for a matched one.

    An island is a connected set (over shared edges) of unmatched charts
    whose mean normals have the same main axis and sign: the charts that one
    box projection keeps continuous across their common edges. Islands are
    numbered in order of their lowest chart.

    Parameters
    ----------
    chart_set : Charts
    matched : (C,) bool
    borders : (face, corner, other) int64 arrays
        From :func:`texfuse.charts.chart_borders`.
    """
    from ._kernels.mapping import cover_islands as cover_islands_kernel

    n = chart_set.count
    island = np.full(n, -1, dtype=np.int64)
    cover_islands_kernel(chart_set.face_chart, borders[0], borders[2], np.ascontiguousarray(matched, dtype=bool),
                         np.ascontiguousarray(chart_set.normal, dtype=np.float64), np.arange(n, dtype=np.int64),
                         island)
    return island


def layout_atlas(chart_set, segs, matching, corners, face_chart, image_shape, pad,
                 chart_group=None, cover_tiles=False) -> AtlasLayout:
    """Lay the charts onto their sources and pack the tiles (steps 1-2 of the module).

    Parameters
    ----------
    chart_set : Charts
    segs : Segments
    matching : Matching
        From :func:`texfuse.matching.match_charts`; tile k (1..M) shows pair k - 1.
    corners : (N, 3, 3) float64
        Corners of the faces to lay out (the mesh's valid faces).
    face_chart : (N,) int64
        Their charts.
    image_shape : (int, int)
        Height and width of the fused texture.
    pad : int
        Texels of padding around each tile.
    chart_group : (C,) int64, optional
        The projection group of every unmatched chart (-1 for matched):
        each group is moved into the texture as a whole. Default: every
        chart its own group.
    cover_tiles : bool
        False: the unmatched charts' faces go to tile 0. True: they go to
        cover tiles after the segment tiles, one per group and
        ``COVER_CELL``-texel cell of the fused texture holding a face
        centroid (each the window its faces cover), so that no two groups
        share texels; tile 0 is then empty.

    Returns
    -------
    AtlasLayout

    Raises
    ------
    TexfuseError
        An atlas of more than ``MAX_ATLAS_TEXELS`` texels.
    """
    from ._kernels.mapping import cover_cells

    h, w = image_shape
    seg_i, chart_j = matching.segment, matching.chart
    n_seg = len(chart_j)
    tile_of_chart = np.zeros(chart_set.count, dtype=np.int64)     # 0: not matched
    tile_of_chart[chart_j] = np.arange(1, n_seg + 1)
    if chart_group is None:
        chart_group = np.where(tile_of_chart > 0, -1, np.arange(chart_set.count))
    face_tile = tile_of_chart[face_chart]
    matched = face_tile > 0
    tile_segment = np.concatenate([[-1], seg_i]).astype(np.int64)
    tile_chart = np.concatenate([[-1], chart_j]).astype(np.int64)
    tile_group = np.full(n_seg + 1, -1, dtype=np.int64)
    tile_cell = np.full((n_seg + 1, 2), -1, dtype=np.int64)
    x = np.zeros((len(corners), 3))
    y = np.zeros((len(corners), 3))
    x[matched], y[matched] = lay_footprints(chart_set, segs, corners[matched], face_chart[matched],
                                            tile_segment[face_tile[matched]], matching.texel_scale)
    bbox = segs.bbox[seg_i]
    off = ~matched
    cover = None
    if off.any():
        group = chart_group[face_chart[off]]
        normal = chart_set.normal[face_chart[off]]
        if not cover_tiles:
            cover = cover_projection(corners[off], normal, group, matching.cover_scale, h, w)
        else:
            cover, bt = cover_projection(corners[off], normal, group, matching.cover_scale, h, w, texels=True)
            # one tile per (group, cell of the face's centroid); the centroids lie in [0, w] x [0, h]
            n_row, n_col = h // COVER_CELL + 1, w // COVER_CELL + 1
            key = np.empty(len(group), dtype=np.int64)
            cover_cells(np.clip(bt, 0.0, cover.size), np.flatnonzero(off), group, h, COVER_CELL, n_row, n_col, x, y,
                        key)
            keys, inverse = compact_ids(key)
            face_tile[off] = n_seg + 1 + inverse
            lowest, _ = group_bounds(inverse, face_chart[off].reshape(-1, 1, 1), len(keys))
            tile_segment = np.concatenate([tile_segment, np.full(len(keys), -1, dtype=np.int64)])
            tile_chart = np.concatenate([tile_chart, lowest[:, 0].astype(np.int64)])
            tile_group = np.concatenate([tile_group, keys // (n_row * n_col)])
            tile_cell = np.vstack([tile_cell, np.stack([keys // n_col % n_row, keys % n_col], axis=1)])
            bbox = np.vstack([bbox, np.tile(np.array(NO_BOX, dtype=np.int64), (len(keys), 1))])
    on = face_tile > 0
    x, y = x[on], y[on]
    window = tile_windows(bbox, face_tile[on], x, y, image_shape)
    if not (face_tile == 0).any():
        window[0] = 0                                             # tile 0 unused: empty
    dest, (atlas_h, atlas_w) = pack_tiles(window, pad)
    if atlas_h * atlas_w > MAX_ATLAS_TEXELS:
        raise TexfuseError(f"the atlas would be {atlas_h} x {atlas_w} texels (more than {MAX_ATLAS_TEXELS}); "
                           f"use a smaller `tol`, another `texel_scale` or mapping='uv'")
    if atlas_h * atlas_w > LARGE_ATLAS_TEXELS:
        log.warning("atlas is %d x %d texels; a smaller tol or another texel_scale makes it smaller",
                    atlas_h, atlas_w)
    return AtlasLayout(window=window, dest=dest, shape=(atlas_h, atlas_w), pad=pad, tile_segment=tile_segment,
                       tile_chart=tile_chart, face_tile=face_tile, x=x, y=y, cover=cover, chart_group=chart_group,
                       cover_tiles=len(tile_chart) - 1 - n_seg, tile_group=tile_group, tile_cell=tile_cell)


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


def seam_edges(chart_set, segs, layout: AtlasLayout, corners, face_ids, borders, image_shape, s, band):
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
    borders : (face, corner, other) int64 arrays
        From :func:`texfuse.charts.chart_borders`.
    image_shape : (int, int)
    s : float
        The texel scale of the segment tiles.
    band : float
        Texels of blending (``seam_blend``).

    Returns
    -------
    tile : (E,) int64
        The tile (1..) whose texels the edge may change: its face's, or
        another cover tile of its group within reach.
    edges : (E, 6) float64
        The edge's ends and the face's third corner, laid (image coordinates).
    affine : (E, 2, 3) float64
        Laid point of the tile -> image point of the fused texture where the
        chart across the edge maps it (its footprint laid onto its segment,
        or its cover projection), from the face's three corners, so exact
        along the edge.

    Notes
    -----
    Every chart across a border must have a tile of its own (1..), blended
    from its side too: a layout with cover tiles (``layout_atlas(...,
    cover_tiles=True)``).
    """
    h = image_shape[0]
    f, k, g = borders
    pos = np.full(len(chart_set.face_chart), -1, dtype=np.int64)
    pos[face_ids] = np.arange(len(face_ids))
    f, g = pos[f], pos[g]
    keep = (f >= 0) & (g >= 0)
    f, k, g = f[keep], k[keep], g[keep]
    tile_f, tile_g = layout.face_tile[f], layout.face_tile[g]
    group = layout.chart_group[chart_set.face_chart[face_ids]]     # (N,) -1 on a segment tile
    # faces of one group (an island of one projection) are mapped alike: nothing to blend between them
    keep = (tile_f > 0) & (tile_g > 0) & ((group[f] < 0) | (group[f] != group[g]))
    f, k, g, tile_f, tile_g = f[keep], k[keep], g[keep], tile_f[keep], tile_g[keep]
    on_index = np.cumsum(layout.face_tile > 0) - 1
    lx, ly = layout.x[on_index[f]], layout.y[on_index[f]]          # (E, 3) laid corners of face f
    n = np.arange(len(f))
    ends = [(k + d) % 3 for d in range(3)]
    edges = np.stack([lx[n, ends[0]], ly[n, ends[0]], lx[n, ends[1]], ly[n, ends[1]],
                      lx[n, ends[2]], ly[n, ends[2]]], axis=1)
    other = chart_set.face_chart[face_ids][g]                     # the chart across each edge
    src = np.zeros((len(f), 3, 2))
    laid = layout.tile_segment[tile_g] >= 0                       # across: a segment tile
    if laid.any():
        sx, sy = lay_footprints(chart_set, segs, corners[f[laid]], other[laid],
                                layout.tile_segment[tile_g[laid]], s)
        src[laid, :, 0], src[laid, :, 1] = sx, sy
    if (~laid).any():                                             # across: the cover projection
        bt = layout.cover.texels(corners[f[~laid]], chart_set.normal[other[~laid]], group[g[~laid]])
        src[~laid, :, 0], src[~laid, :, 1] = bt[..., 0], h - bt[..., 1]
    # affine from the face's laid corners (rows x, y, 1) to the neighbour's image points
    a = np.stack([lx, ly, np.ones_like(lx)], axis=2)               # (E, 3, 3)
    ok = np.abs(np.linalg.det(a)) > 1e-9
    edges, tile_f, group_f = edges[ok], tile_f[ok], group[f[ok]]
    affine = np.linalg.solve(a[ok], src[ok]).transpose(0, 2, 1) if ok.any() else np.zeros((0, 2, 3))
    # an edge of a cover tile's group also bounds the texels of that group's other cover tiles near it
    cover = group_f >= 0
    if cover.any() and layout.cover_tiles:
        extra_edge, extra_tile = _nearby_cover_tiles(layout, edges[cover], group_f[cover], band)
        index = np.flatnonzero(cover)[extra_edge]
        keep = extra_tile != tile_f[index]
        index, extra_tile = index[keep], extra_tile[keep]
        tile_f = np.concatenate([tile_f, extra_tile])
        edges = np.concatenate([edges, edges[index]])
        affine = np.concatenate([affine, affine[index]])
    return tile_f, edges, affine


def _nearby_cover_tiles(layout: AtlasLayout, edges, group, band):
    """(edge, tile) pairs: the cover tiles of each edge's group whose padded window meets its band."""
    first = layout.count - layout.cover_tiles
    cells = layout.tile_cell[first:]
    win = layout.window[first:]
    reach = band + layout.pad + 1
    # how far a cover tile's window reaches beyond its cell, in cells
    over = np.maximum(np.maximum(cells[:, 0] * COVER_CELL - win[:, 0], win[:, 0] + win[:, 2] - (cells[:, 0] + 1)
                                 * COVER_CELL), np.maximum(cells[:, 1] * COVER_CELL - win[:, 1],
                                                           win[:, 1] + win[:, 3] - (cells[:, 1] + 1) * COVER_CELL))
    spread = 1 + int(np.ceil(max(float(over.max()), 0.0) / COVER_CELL)) if len(over) else 1
    y_lo = np.floor((np.minimum(edges[:, 1], edges[:, 3]) - reach) / COVER_CELL).astype(np.int64) - spread
    y_hi = np.floor((np.maximum(edges[:, 1], edges[:, 3]) + reach) / COVER_CELL).astype(np.int64) + spread
    x_lo = np.floor((np.minimum(edges[:, 0], edges[:, 2]) - reach) / COVER_CELL).astype(np.int64) - spread
    x_hi = np.floor((np.maximum(edges[:, 0], edges[:, 2]) + reach) / COVER_CELL).astype(np.int64) + spread
    ny, nx = y_hi - y_lo + 1, x_hi - x_lo + 1
    count = ny * nx
    edge = np.repeat(np.arange(len(edges)), count)
    step = np.arange(int(count.sum())) - np.repeat(np.cumsum(count) - count, count)
    cy = y_lo[edge] + step // nx[edge]
    cx = x_lo[edge] + step % nx[edge]
    # look the (group, cell) keys up among the cover tiles'
    lo = min(int(cells.min()), int(cy.min())) - 1
    span = max(int(cells.max()), int(cy.max()), int(cx.max())) - lo + 2
    tile_key = (layout.tile_group[first:] * span + (cells[:, 0] - lo)) * span + (cells[:, 1] - lo)
    order = np.argsort(tile_key)
    key = (group[edge] * span + (cy - lo)) * span + (cx - lo)
    at = np.minimum(np.searchsorted(tile_key[order], key), len(order) - 1)
    hit = tile_key[order][at] == key
    edge, tile = edge[hit], first + order[at[hit]]
    # keep the tiles whose padded window meets the edge's band
    w = layout.window[tile]
    meets = ((w[:, 0] - reach <= np.maximum(edges[edge, 1], edges[edge, 3]))
             & (w[:, 0] + w[:, 2] + reach >= np.minimum(edges[edge, 1], edges[edge, 3]))
             & (w[:, 1] - reach <= np.maximum(edges[edge, 0], edges[edge, 2]))
             & (w[:, 1] + w[:, 3] + reach >= np.minimum(edges[edge, 0], edges[edge, 2])))
    return edge[meets], tile[meets]


def blend_seams(atlas, fused, layout: AtlasLayout, tile, edges, affine, band) -> None:
    """Blend every tile's texels near its chart's border with the texture across it, in place.

    Within ``band`` texels of a border edge, a texel mixes in the fused
    texture where the neighbouring chart's mapping (extended across the
    edge) puts it, half and half at the edge (the neighbour's tile does the
    same from its side): the colour is continuous across the border, and
    fades to each chart's own texture over ``band`` texels. Tile 0 is left
    as it is.

    Parameters
    ----------
    atlas : (Ha, Wa, 3) uint8
        From :func:`fill_atlas`; modified.
    fused : (H, W, 3) uint8
    layout : AtlasLayout
    tile, edges, affine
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
                np.ascontiguousarray(affine[order]), layout.window,
                layout.dest, layout.pad, float(band), fused, atlas)


def atlas_uvs(layout: AtlasLayout, corners, face_chart, chart_normal, image_shape):
    """(N, 3, 2) UVs into the atlas of the laid-out faces (step 4).

    Faces on tiles 1.. get their laid corners moved into their tile. The
    others get the fused texture (tile 0) through ``layout.cover``: box
    projection along the main axis of their chart's mean normal
    ``chart_normal (N, 3)`` at the cover scale, each group kept inside the
    tile. v is up (SPEC 9).

    Parameters
    ----------
    layout : AtlasLayout
    corners : (N, 3, 3) float64
    face_chart : (N,) int64
    chart_normal : (N, 3) float64
        The mean normal of each face's chart.
    image_shape : (int, int)
        Height and width of the fused texture (tile 0).
    """
    from ._kernels.mapping import tile_texels

    h, w = image_shape
    atlas_h, atlas_w = layout.shape
    dest, window = layout.dest, layout.window
    # atlas texel coordinates (x right, y down), then (u, v) with v up
    tex = np.zeros((len(corners), 3, 2))
    tile_texels(layout.face_tile, layout.x, layout.y, dest, window, tex)
    off = layout.face_tile == 0
    if off.any():
        group = layout.chart_group[face_chart[off]]
        bt = np.clip(layout.cover.texels(corners[off], chart_normal[off], group), 0.0, layout.cover.size)
        tex[off, :, 0] = dest[0, 1] + bt[..., 0]
        tex[off, :, 1] = dest[0, 0] + h - bt[..., 1]
    uvs = np.empty_like(tex)
    uvs[..., 0] = tex[..., 0] / atlas_w
    uvs[..., 1] = 1.0 - tex[..., 1] / atlas_h
    return uvs
