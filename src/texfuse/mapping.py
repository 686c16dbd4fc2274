"""Stage 6: segment -> chart matching, the texture atlas and the mesh's UVs.

The paper maps each fused region (segment) onto a part of the mesh of
compatible size and direction rather than pasting the whole image on the
object. ``map_texture`` does that in three steps (SPEC section 6):

1. features of the segments (pixel area, bounding box, centroid, principal
   axis, elongation, entropy) and of the charts (stage 5, ``texfuse.charts``);
2. a one-to-one assignment of segments to charts whose area ratio is within
   ``tol``, minimising ``|ln area ratio| + 0.25 |ln elongation ratio|``;
3. the atlas: tile 0 is the whole fused texture, every matched segment gets a
   tile holding its bounding-box patch at the tile's top-left corner (paper
   Fig. 8), and each matched chart's footprint is laid onto its segment.

``mapping="uv"`` instead keeps (or makes) plain UVs and maps the whole fused
texture.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np

from .charts import compute_charts, principal_axis
from .errors import TexfuseError
from .mesh import Mesh, TexturedMesh
from .params import MAPPINGS, PROJECTIONS, MappingParams  # noqa: F401 (MAPPINGS, PROJECTIONS: names of v0.1)

log = logging.getLogger("texfuse")

#: the orientation term's weight in the matching cost
ORIENTATION_WEIGHT = 0.25
#: exact assignment while segments x charts is at most this
EXACT_LIMIT = 10**6
#: a larger atlas is refused (about 800 MB of RGB texels)
MAX_ATLAS_TEXELS = 2**28

#: columns of ``MappingReport.tiles``
TILE_FIELDS = ("segment", "chart", "atlas_row", "atlas_col", "height", "width", "source_row", "source_col")

NO_COMPATIBLE_CHART = "no chart within the area tolerance"
CHARTS_TAKEN = "every compatible chart went to another segment"
NO_COMPATIBLE_SEGMENT = "no segment within the area tolerance"
SEGMENTS_TAKEN = "every compatible segment went to another chart"
EMPTY_SEGMENT = "the label has no pixels"


# ---------------------------------------------------------------------------
# results

@dataclass
class Segments:
    """Features of the R segments (regions) of a fused texture.

    Attributes
    ----------
    area : (R,) int64
        Pixel count.
    bbox : (R, 4) int64
        row0, col0, row1, col1 (end exclusive).
    centroid : (R, 2) float64
        x (to the right) and y (down) in continuous pixel coordinates, pixel
        (i, j) covering [j, j + 1) x [i, i + 1).
    angle : (R,) float64
        Principal-axis angle, radians in (-pi/2, pi/2], counter-clockwise
        from the +x axis with y (v) up.
    elongation : (R,) float64
        sqrt(major / minor eigenvalue) of the second moments (each pixel a
        unit square), >= 1.
    entropy : (R,) float64
        GLCM entropy of the segment in its chosen input ("complexity").
    """

    area: np.ndarray
    bbox: np.ndarray
    centroid: np.ndarray
    angle: np.ndarray
    elongation: np.ndarray
    entropy: np.ndarray

    @property
    def count(self) -> int:
        """Number of segments R."""
        return int(self.area.shape[0])


@dataclass
class MappingReport:
    """What ``map_texture`` did; ``to_dict()`` is JSON-serialisable.

    Attributes
    ----------
    mapping : str
        ``"segments"`` or ``"uv"``.
    texel_scale : float
        World units per texel side (s).
    segments, charts : int
        Numbers of segments and charts.
    matched : list of (segment, chart, area_ratio)
        area_ratio = chart area / segment world area.
    unmatched_segments, unmatched_charts : dict[str, list[int]]
        Reason -> indices.
    skipped_faces : dict[str, int]
        Faces dropped by reason (non_finite, zero_area, duplicate).
    assignment : str
        ``"exact"`` (scipy's linear_sum_assignment), ``"greedy"`` or ``"none"``.
    atlas_size : (int, int)
        Height and width of the atlas texture (``to_dict`` gives [width, height], as every size in JSON).
    projection : str or None
        The UV projection of ``mapping="uv"``, or the one of unmatched charts.
    tiles : (T, 8) int64
        One row per atlas tile (tile 0 the background): segment, chart (-1
        for tile 0), atlas row and column of its top-left texel (padding
        excluded), height, width, and the row and column of the fused
        texture the tile's top-left texel comes from.
    timings : dict[str, float]
        Seconds per step.
    params : dict
    """

    mapping: str
    texel_scale: float
    segments: int
    charts: int
    matched: list = field(default_factory=list)
    unmatched_segments: dict = field(default_factory=dict)
    unmatched_charts: dict = field(default_factory=dict)
    skipped_faces: dict = field(default_factory=dict)
    assignment: str = "none"
    atlas_size: tuple = (0, 0)
    projection: str | None = None
    tiles: np.ndarray = field(default_factory=lambda: np.zeros((0, 8), dtype=np.int64))
    timings: dict = field(default_factory=dict)
    params: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        """A JSON-serialisable dict, with counts next to the lists."""
        return {
            "mapping": self.mapping,
            "texel_scale": float(self.texel_scale),
            "segments": int(self.segments),
            "charts": int(self.charts),
            "matched_count": len(self.matched),
            "matched": [{"segment": int(s), "chart": int(c), "area_ratio": float(r)} for s, c, r in self.matched],
            "unmatched_segments": {k: [int(i) for i in v] for k, v in self.unmatched_segments.items()},
            "unmatched_charts": {k: [int(i) for i in v] for k, v in self.unmatched_charts.items()},
            "skipped_faces": {k: int(v) for k, v in self.skipped_faces.items()},
            "skipped_faces_total": int(sum(self.skipped_faces.values())),
            "assignment": self.assignment,
            "atlas_size": [int(self.atlas_size[1]), int(self.atlas_size[0])],  # [width, height], as every size
            "projection": self.projection,
            "tiles": [dict(zip(TILE_FIELDS, map(int, row))) for row in np.asarray(self.tiles)],
            "timings": {k: float(v) for k, v in self.timings.items()},
            "params": dict(self.params),
        }


# ---------------------------------------------------------------------------
# segment features

def segment_features(labels: np.ndarray, entropy: np.ndarray | None = None) -> Segments:
    """Pixel area, bounding box, centroid, principal axis and elongation of every region.

    Parameters
    ----------
    labels : (H, W) int
        Region labels 0..R-1, every pixel labelled.
    entropy : (R,) float64, optional
        The entropy of each region in its chosen input; zeros when None.

    Returns
    -------
    Segments
    """
    from ._kernels.mapping import segment_moments

    labels = np.ascontiguousarray(labels, dtype=np.int32)
    h, w = labels.shape
    count = int(labels.max()) + 1 if labels.size else 0
    area = np.zeros(count, dtype=np.int64)
    sums = np.zeros((count, 5))
    bbox = np.zeros((count, 4), dtype=np.int64)
    bbox[:, 0], bbox[:, 1] = h, w
    segment_moments(labels, area, sums, bbox)
    bbox[area == 0] = 0
    safe = np.maximum(area, 1).astype(np.float64)
    m = sums / safe[:, None]
    # moments in x = column, y = -row (v up); the +0.5 of pixel centres cancels in central moments,
    # and each pixel adds its own 1/12 as a unit square
    sx, sy = m[:, 0], -m[:, 1]
    cxx = m[:, 2] - sx * sx + 1.0 / 12.0
    cyy = m[:, 3] - sy * sy + 1.0 / 12.0
    cxy = -m[:, 4] - sx * sy
    angle, elongation = principal_axis(cxx, cyy, cxy)
    centroid = np.stack([sx + 0.5, -sy + 0.5], axis=1)
    ent = np.zeros(count) if entropy is None else np.asarray(entropy, dtype=np.float64)
    return Segments(area, bbox, centroid, angle, elongation, ent)


# ---------------------------------------------------------------------------
# matching

def texel_scale_for(texel_scale, chart_area, segment_area, total_area, image_shape) -> float:
    """The texel scale s (world units per texel side), SPEC stage 6.

    ``"auto"``: s^2 = median chart area / median segment pixel area;
    ``"cover"``: s^2 = total mesh area / (H W); a positive number: s itself.
    """
    if isinstance(texel_scale, str):
        if texel_scale == "auto":
            s2 = np.median(chart_area) / np.median(segment_area)
        elif texel_scale == "cover":
            s2 = total_area / (image_shape[0] * image_shape[1])
        else:
            raise TexfuseError(f"`texel_scale` must be 'auto', 'cover' or a positive number, got {texel_scale!r}")
        return float(np.sqrt(s2))
    try:
        s = float(texel_scale)
    except (TypeError, ValueError):
        raise TexfuseError(f"`texel_scale` must be 'auto', 'cover' or a positive number, got {texel_scale!r}") from None
    if not np.isfinite(s) or s <= 0:
        raise TexfuseError(f"`texel_scale` must be a positive number, got {texel_scale!r}")
    return s


def match_segments(segment_area, segment_elongation, chart_area, chart_elongation, tol,
                   exact_limit=EXACT_LIMIT):
    """One-to-one assignment of segments to charts of compatible area (SPEC stage 6).

    Parameters
    ----------
    segment_area : (S,) float64
        World areas of the segments (pixels x s^2).
    segment_elongation : (S,) float64
    chart_area : (C,) float64
    chart_elongation : (C,) float64
    tol : float
        A pair is compatible when chart area / segment area is in [1/tol, tol].
    exact_limit : int
        Use the exact assignment while S x C is at most this.

    Returns
    -------
    seg, chart : (M,) int64
        The matched pairs, sorted by segment.
    method : str
        ``"exact"``: first the most pairs, then the least total cost
        ``|ln area ratio| + 0.25 |ln elongation ratio|``, by
        ``scipy.optimize.linear_sum_assignment`` with incompatible pairs
        priced out. ``"greedy"``: segments, largest first, each take the free
        chart nearest in log area within ``tol`` (two union-find "next free"
        arrays over the sorted chart areas, O((S + C) log C)); the
        orientation term is not used and the count is not guaranteed maximal.
    """
    n_s, n_c = len(segment_area), len(chart_area)
    log_tol = float(np.log(tol)) * (1 + 1e-12)
    if n_s == 0 or n_c == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), "none"
    ls, lc = np.log(segment_area), np.log(chart_area)
    if n_s * n_c <= exact_limit:
        from scipy.optimize import linear_sum_assignment

        d_area = np.abs(lc[None, :] - ls[:, None])
        cost = d_area + ORIENTATION_WEIGHT * np.abs(np.log(chart_elongation)[None, :]
                                                   - np.log(segment_elongation)[:, None])
        ok = d_area <= log_tol
        if not ok.any():
            return np.zeros(0, np.int64), np.zeros(0, np.int64), "exact"
        # an incompatible pair costs more than any full set of compatible ones,
        # so the assignment first maximises the number of compatible pairs
        price = (min(n_s, n_c) + 1) * (float(cost[ok].max()) + 1.0)
        cost = np.where(ok, cost, price)
        rows, cols = linear_sum_assignment(cost)
        keep = ok[rows, cols]
        return rows[keep].astype(np.int64), cols[keep].astype(np.int64), "exact"
    from ._kernels.mapping import greedy_match

    order_c = np.argsort(lc, kind="stable")
    order_s = np.argsort(-ls, kind="stable").astype(np.int64)
    match = np.full(n_s, -1, dtype=np.int64)
    greedy_match(np.ascontiguousarray(lc[order_c]), ls, order_s, log_tol, match)
    seg = np.flatnonzero(match >= 0)
    return seg.astype(np.int64), order_c[match[seg]].astype(np.int64), "greedy"


def _unmatched_reasons(log_a, log_b, matched_a, log_tol, none_reason, taken_reason):
    """Reason -> indices for the items of ``a`` left unmatched (compatibility by sorted search)."""
    sorted_b = np.sort(log_b)
    lo = np.searchsorted(sorted_b, log_a - log_tol, side="left")
    hi = np.searchsorted(sorted_b, log_a + log_tol, side="right")
    has = hi > lo
    free = np.ones(len(log_a), dtype=bool)
    free[matched_a] = False
    out = {}
    none = np.flatnonzero(free & ~has)
    taken = np.flatnonzero(free & has)
    if none.size:
        out[none_reason] = none.tolist()
    if taken.size:
        out[taken_reason] = taken.tolist()
    return out


# ---------------------------------------------------------------------------
# projections (UVs in [0, 1] of one texture, per corner)

def _box_axes(normal):
    """(N, 2) indices of the (u, v) world axes for box projection along each normal's main axis.

    The pairs keep the projected triangles counter-clockwise seen from the
    front: +x (y, z), -x (z, y), +y (z, x), -y (x, z), +z (x, y), -z (y, x).
    """
    main = np.argmax(np.abs(normal), axis=1)
    positive = normal[np.arange(len(normal)), main] >= 0
    table = np.array([[[2, 1], [1, 2]], [[0, 2], [2, 0]], [[1, 0], [0, 1]]])  # [axis][positive]
    return table[main, positive.astype(int)]


def box_frame(corners, h, w):
    """Origin (3,) and texels per world unit that fit the bounding box of ``corners`` into an h x w tile."""
    flat = corners.reshape(-1, 3)
    lo = flat.min(axis=0)
    extent = float(np.max(flat.max(axis=0) - lo))
    return lo, min(h, w) / max(extent, 1e-300)


def box_texels(corners, normal, lo, scale):
    """Box projection: (N, 3, 2) texel coordinates (x right, y up) of triangle ``corners (N, 3, 3)``.

    Each face (or chart, through ``normal (N, 3)``) is projected along the
    main axis of its normal; world coordinates are taken from ``lo (3,)``
    and multiplied by ``scale`` texels per world unit.
    """
    axes = _box_axes(normal)
    rel = corners - lo
    n = np.arange(len(corners))[:, None]
    k = np.arange(3)[None, :]
    u = rel[n, k, axes[:, 0:1]]
    v = rel[n, k, axes[:, 1:2]]
    return np.stack([u, v], axis=2) * scale


def spherical_uvs(corners, centre, cylindrical=False, z_range=None):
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


# ---------------------------------------------------------------------------
# the public function

def check_parameters(**kwargs) -> MappingParams:
    """The :class:`~texfuse.params.MappingParams` of ``map_texture``'s keyword arguments (checked).

    Raises
    ------
    TexfuseError
        Naming the first bad or unknown parameter.
    """
    return MappingParams.from_kwargs("map_texture", **kwargs)


def map_texture(mesh, fusion_result, mapping="segments", *, charts="planar", chart_angle=30.0,
                texel_scale="auto", tol=2.0, projection="auto", padding=4, outside_color=None,
                exact_limit=EXACT_LIMIT, progress=None):
    """Map a fused texture onto a mesh: segments onto compatible charts, in one atlas (SPEC stage 6).

    Parameters
    ----------
    mesh : Mesh
        The object (not modified). Its own texture is not used.
    fusion_result : FusionResult
        Needs ``.fused (H, W, 3) uint8``, ``.labels (H, W) int32`` (regions
        0..R-1) and, for the segments' "complexity", ``.choice`` and
        ``.entropy``.
    mapping : {"segments", "uv"}
        ``"segments"``: the paper's method, below. ``"uv"``: plain UVs (the
        mesh's own, or a projection) on the whole fused texture.
    charts : {"planar", "triangles"}
        Chart method of stage 5 (``texfuse.charts.compute_charts``).
    chart_angle : float
        Degrees, for ``charts="planar"``.
    texel_scale : "auto", "cover" or float
        World units per texel side; see :func:`texel_scale_for`.
    tol : float
        Area-ratio tolerance, > 1: compatible when chart area / segment
        world area is in [1/tol, tol].
    projection : {"auto", "mesh", "spherical", "cylindrical", "box"}
        For ``mapping="uv"``: ``"mesh"`` keeps the mesh's UVs, ``"auto"``
        keeps them when present and uses ``"box"`` otherwise. Spherical and
        cylindrical are about the z axis through the bounding-box centre.
        For ``mapping="segments"`` unmatched charts always use box projection.
    padding : int
        Texels of padding around each atlas tile, >= 4 for
        ``mapping="segments"`` (SPEC); the tile's edge texels are repeated
        into it so bilinear sampling does not bleed between tiles.
    outside_color : (3,) int or None
        None: a tile's texels around its segment come from the fused texture
        (clamped at the image border). A colour: texels outside the
        segment's mask get that colour.
    exact_limit : int
        Exact assignment while segments x charts <= this, else greedy.
    progress : optional
        A ``texfuse.progress`` object.

    Returns
    -------
    textured : TexturedMesh
        Skipped faces dropped and unused vertices removed; UVs (F', 3, 2)
        per corner into ``texture``, the atlas (``mapping="segments"``) or
        the fused texture (``mapping="uv"``, with a few wrapped columns
        appended for spherical and cylindrical projections so that faces
        across the seam sample the right texels with the default clamp).
    report : MappingReport
        Counts, the matched pairs, the unmatched segments and charts by
        reason (no partner within ``tol``; every compatible partner taken; a
        label with no pixels), the skipped faces by reason, and the atlas
        tiles (``report.tiles``).

    Raises
    ------
    TexfuseError
        A bad parameter, a fusion result whose labels do not fit its
        texture, a mesh with no usable face, or an atlas over
        ``MAX_ATLAS_TEXELS``.

    Notes
    -----
    The atlas (paper Fig. 8): tile 0 is the fused texture. A matched
    segment's tile is the window of the fused texture that holds both its
    bounding box and the chart footprint laid onto it; when the footprint
    stays right of and below the bounding box's top-left corner, the patch
    sits exactly at the tile's top-left corner. The footprint (chart
    vertices in the chart's (e1, e2) frame, divided by s) is rotated so that
    e1 follows the segment's principal axis (angles counter-clockwise, v
    up), its centroid put on the segment's centroid. Tiles are shelf-packed
    (tallest first) into an atlas about as wide as the fused texture or the
    square root of the total tile area, whichever is larger.

    Unmatched charts are box-projected into tile 0, each chart along the
    main axis of its mean normal, at one scale that fits the mesh's
    bounding box into the texture.

    References
    ----------
    Paper section "Texture mapping" and Fig. 8; SPEC sections 5, 6 and 9.

    Examples
    --------
    >>> from texfuse import fuse, primitive  # doctest: +SKIP
    >>> textured, report = map_texture(primitive("torus"), fuse(["a.png", "b.png"]))  # doctest: +SKIP
    >>> textured.uvs.shape, report.to_dict()["matched_count"] > 0  # doctest: +SKIP
    ((4096, 3, 2), True)
    """
    from .progress import ensure

    # validate
    if not isinstance(mesh, Mesh):
        raise TexfuseError(f"`mesh` must be a texfuse Mesh, got {type(mesh).__name__}")
    p = MappingParams(mapping=mapping, charts=charts, chart_angle=chart_angle, texel_scale=texel_scale, tol=tol,
                      projection=projection, padding=padding, outside_color=outside_color, exact_limit=exact_limit)
    tol, padding, exact_limit = p.tol, p.padding, p.exact_limit
    outside_color = None if p.outside_color is None else np.rint(p.outside_color).astype(np.uint8)
    fused = getattr(fusion_result, "fused", None)
    labels = getattr(fusion_result, "labels", None)
    if fused is None or labels is None:
        raise TexfuseError("`fusion_result` must have `.fused` and `.labels` (a texfuse FusionResult)")
    fused = np.asarray(fused)
    labels = np.asarray(labels)
    if fused.ndim == 2:
        fused = np.repeat(fused[:, :, None], 3, axis=2)
    if fused.ndim != 3 or fused.shape[2] not in (3, 4) or fused.shape[0] == 0 or fused.shape[1] == 0:
        raise TexfuseError(f"`fusion_result.fused` must have shape (H, W, 3), got {fused.shape}")
    if labels.shape != fused.shape[:2]:
        raise TexfuseError(f"`fusion_result.labels` (shape {labels.shape}) must have the shape of "
                           f"`fusion_result.fused` (shape {fused.shape[:2]})")
    if not np.issubdtype(labels.dtype, np.integer) or labels.min() < 0:
        raise TexfuseError("`fusion_result.labels` must hold integer region labels 0..R-1")
    progress = ensure(progress)
    params = p.asdict()

    # coerce
    if fused.dtype != np.uint8:
        fused = np.clip(np.rint(fused), 0, 255).astype(np.uint8)
    fused = np.ascontiguousarray(fused[:, :, :3])
    labels = np.ascontiguousarray(labels, dtype=np.int32)
    timings = {}

    t0 = time.perf_counter()
    chart_set = compute_charts(mesh, "triangles" if mapping == "uv" else charts, chart_angle, progress=progress)
    timings["charts"] = time.perf_counter() - t0
    valid = chart_set.face_chart >= 0
    if not valid.any():
        raise TexfuseError(f"`mesh` {mesh.name!r} has no usable face "
                           f"({chart_set.skipped_faces} of {len(mesh.faces)} skipped: {chart_set.skipped})")
    if chart_set.skipped_faces:
        log.info("mesh %s: %d faces skipped (%s)", mesh.name or "", chart_set.skipped_faces,
                 ", ".join(f"{k} {v}" for k, v in chart_set.skipped.items() if v))

    if mapping == "uv":
        return _map_uv(mesh, fused, labels, fusion_result, chart_set, projection, params, timings)
    return _map_segments(mesh, fused, labels, fusion_result, chart_set, texel_scale, tol, int(padding),
                         outside_color, exact_limit, params, timings, progress)


def _chosen_entropy(fusion_result, count):
    """(R,) entropy of each region in its chosen input, zeros when not available."""
    try:
        entropy = np.asarray(fusion_result.entropy, dtype=np.float64)
        choice = np.asarray(fusion_result.choice, dtype=np.int64)
        return entropy[choice, np.arange(count)]
    except (AttributeError, IndexError, ValueError, TypeError):
        return np.zeros(count)


def _compact(mesh, valid, uvs):
    """The TexturedMesh parts of the valid faces only, unused vertices removed."""
    faces = mesh.faces[valid]
    used, inverse = np.unique(faces, return_inverse=True)
    return mesh.vertices[used], inverse.reshape(faces.shape), uvs


def _map_uv(mesh, fused, labels, fusion_result, chart_set, projection, params, timings):
    """``mapping="uv"``: the mesh's own UVs or a projection, onto the whole fused texture."""
    t0 = time.perf_counter()
    valid = chart_set.face_chart >= 0
    skipped = dict(chart_set.skipped)
    h, w = fused.shape[:2]
    used = projection
    if projection in ("auto", "mesh"):
        if mesh.uvs is not None:
            used = "mesh"
        elif projection == "mesh":
            raise TexfuseError(f"`projection` 'mesh': mesh {mesh.name!r} has no UVs of its own")
        else:
            used = "box"
    if used == "mesh":  # faces whose own UVs are not finite are skipped like bad geometry
        bad_uv = valid & ~np.isfinite(mesh.uvs).all(axis=(1, 2))
        if bad_uv.any():
            skipped["non_finite_uv"] = int(bad_uv.sum())
            valid = valid & ~bad_uv
    corners = mesh.vertices[mesh.faces[valid]]
    texture = fused.copy()  # the textured mesh owns its texture
    if used == "mesh":
        uvs = mesh.uvs[valid]
    elif used == "box":
        lo, scale = box_frame(corners, h, w)
        normal = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
        tex = box_texels(corners, normal, lo, scale)
        uvs = tex / np.array([w, h], dtype=np.float64)
    else:
        flat = corners.reshape(-1, 3)
        lo, hi = flat.min(axis=0), flat.max(axis=0)
        uvs = spherical_uvs(corners, 0.5 * (lo + hi), cylindrical=used == "cylindrical", z_range=(lo[2], hi[2]))
        # faces across the seam reach u > 1: append that many wrapped columns
        over = float(uvs[..., 0].max()) - 1.0
        extra = int(np.ceil(max(over, 0.0) * w)) + 2 if over > 0 else 0
        if extra:
            extra = min(extra, w)
            texture = np.ascontiguousarray(np.concatenate([fused, fused[:, :extra]], axis=1))
            uvs = uvs * np.array([w / (w + extra), 1.0])
    vertices, faces, uvs = _compact(mesh, valid, uvs)
    timings["uvs"] = time.perf_counter() - t0
    report = MappingReport(mapping="uv", texel_scale=0.0, segments=int(labels.max()) + 1,
                           charts=0, skipped_faces=skipped, assignment="none",
                           atlas_size=texture.shape[:2], projection=used, timings=timings, params=params)
    return TexturedMesh(vertices, faces, uvs, texture), report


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


def _map_segments(mesh, fused, labels, fusion_result, chart_set, texel_scale, tol, pad, outside_color,
                  exact_limit, params, timings, progress):
    """``mapping="segments"``: match segments to charts, build the atlas, make every corner's UV."""
    from ._kernels.mapping import fill_atlas

    h, w = fused.shape[:2]
    valid = chart_set.face_chart >= 0
    with progress.stage("matching"):
        t0 = time.perf_counter()
        segs = segment_features(labels)
        segs.entropy = _chosen_entropy(fusion_result, segs.count)
        present = segs.area > 0
        s = texel_scale_for(texel_scale, chart_set.area, segs.area[present], chart_set.area.sum(), (h, w))
        seg_world = segs.area * s * s
        ids = np.flatnonzero(present)
        seg_i, chart_j, method = match_segments(seg_world[ids], segs.elongation[ids], chart_set.area,
                                                chart_set.elongation, tol, exact_limit)
        seg_i = ids[seg_i]
        ratio = chart_set.area[chart_j] / seg_world[seg_i]
        log_tol = float(np.log(tol)) * (1 + 1e-12)
        unmatched_segments = _unmatched_reasons(np.log(seg_world[ids]), np.log(chart_set.area),
                                                np.searchsorted(ids, seg_i), log_tol,
                                                NO_COMPATIBLE_CHART, CHARTS_TAKEN)
        unmatched_segments = {k: ids[np.asarray(v, dtype=np.int64)].tolist()
                              for k, v in unmatched_segments.items()}
        if not present.all():
            unmatched_segments[EMPTY_SEGMENT] = np.flatnonzero(~present).tolist()
        unmatched_charts = _unmatched_reasons(np.log(chart_set.area), np.log(seg_world[ids]), chart_j, log_tol,
                                              NO_COMPATIBLE_SEGMENT, SEGMENTS_TAKEN)
        timings["matching"] = time.perf_counter() - t0

    with progress.stage("atlas"):
        t0 = time.perf_counter()
        face_ids = np.flatnonzero(valid)
        fchart = chart_set.face_chart[face_ids]
        corners = mesh.vertices[mesh.faces[face_ids]]                 # (N, 3, 3)
        tile_of_chart = np.zeros(chart_set.count, dtype=np.int64)     # 0: not matched
        tile_of_chart[chart_j] = np.arange(1, len(chart_j) + 1)
        ftile = tile_of_chart[fchart]
        on = ftile > 0
        tile_seg = np.concatenate([[-1], seg_i]).astype(np.int64)

        # layout
        x, y = lay_footprints(chart_set, segs, corners[on], fchart[on], tile_seg[ftile[on]], s)
        window = tile_windows(segs.bbox[seg_i], ftile[on], x, y, (h, w))
        dest, (atlas_h, atlas_w) = pack_tiles(window, pad)
        if atlas_h * atlas_w > MAX_ATLAS_TEXELS:
            raise TexfuseError(f"the atlas would be {atlas_h} x {atlas_w} texels (more than {MAX_ATLAS_TEXELS}); "
                               f"use a smaller `tol`, another `texel_scale` or mapping='uv'")
        if atlas_h * atlas_w > 64 * 1024 * 1024:
            log.warning("atlas is %d x %d texels; a smaller tol or another texel_scale makes it smaller",
                        atlas_h, atlas_w)

        # allocate + kernel
        atlas = np.zeros((atlas_h, atlas_w, 3), dtype=np.uint8)
        use_outside = outside_color is not None
        fill_atlas(fused, labels, window, dest, tile_seg, outside_color if use_outside else np.zeros(3, np.uint8),
                   use_outside, pad, atlas)

        # UVs: atlas texel coordinates (x right, y down), matched faces in their tiles and the
        # others box-projected into tile 0, then (u, v) with v up
        tex = np.zeros((len(face_ids), 3, 2))
        t = ftile[on][:, None]
        tex[on, :, 0] = dest[t, 1] + x - window[t, 1]
        tex[on, :, 1] = dest[t, 0] + y - window[t, 0]
        off = ~on
        if off.any():
            lo, scale = box_frame(corners, h, w)
            bt = box_texels(corners[off], chart_set.normal[fchart[off]], lo, scale)
            tex[off, :, 0] = dest[0, 1] + bt[..., 0]
            tex[off, :, 1] = dest[0, 0] + h - bt[..., 1]
        uvs = np.empty_like(tex)
        uvs[..., 0] = tex[..., 0] / atlas_w
        uvs[..., 1] = 1.0 - tex[..., 1] / atlas_h
        vertices, faces, uvs = _compact(mesh, valid, uvs)
        timings["atlas"] = time.perf_counter() - t0

    matched = [(int(a), int(b), float(r)) for a, b, r in zip(seg_i, chart_j, ratio)]
    tiles = np.column_stack([tile_seg, np.concatenate([[-1], chart_j]), dest, window[:, 2:], window[:, :2]])
    report = MappingReport(mapping="segments", texel_scale=s, segments=segs.count, charts=chart_set.count,
                           matched=matched, unmatched_segments=unmatched_segments,
                           unmatched_charts=unmatched_charts, skipped_faces=dict(chart_set.skipped),
                           assignment=method, atlas_size=(atlas_h, atlas_w), projection="box", tiles=tiles,
                           timings=timings, params=params)
    return TexturedMesh(vertices, faces, uvs, atlas), report
