"""Stage 6: segment -> chart matching, the texture atlas and the mesh's UVs.

The paper maps each fused region (segment) onto a part of the mesh of
compatible size and direction rather than pasting the whole image on the
object. ``map_texture`` does that in its steps (SPEC section 6), each in a
module of its own:

1. the charts of the mesh and their features (stage 5, ``texfuse.charts``);
2. the features of the segments (``texfuse.segments``);
3. a one-to-one assignment of segments to charts whose area ratio is within
   ``tol`` (``texfuse.matching``);
4. the atlas (``texfuse.atlas``): tile 0 is the whole fused texture, every
   matched segment gets a tile holding its bounding-box patch at the tile's
   top-left corner (paper Fig. 8), each matched chart's footprint is laid
   onto its segment, and the other charts are box-projected into tile 0
   (``texfuse.projections``).

``mapping="uv"`` instead keeps (or makes) plain UVs and maps the whole fused
texture.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from dataclasses import dataclass, field

import numpy as np

from .atlas import (MAX_ATLAS_TEXELS, TILE_FIELDS, atlas_uvs, blend_seams, cover_islands,  # noqa: F401
                    fill_atlas, layout_atlas, seam_edges)
from .camera import check_extent
from .charts import chart_borders, compute_charts
from .errors import TexfuseError
from .geometry import MAX_MODEL_COORDINATE
from .matching import EXACT_LIMIT, match_charts
from .mesh import Mesh, TexturedMesh, checked_arrays
from .params import MappingParams
from .projections import compact_ids, projected_uvs, resolve_projection
from .segments import chosen_entropy, segment_features

# the names of v0.1 stay importable from here: MAX_ATLAS_TEXELS above and these
from .atlas import lay_footprints, pack_tiles, tile_windows  # noqa: F401, I001
from .matching import (CHARTS_TAKEN, EMPTY_SEGMENT, NO_COMPATIBLE_CHART, NO_COMPATIBLE_SEGMENT,  # noqa: F401
                       ORIENTATION_WEIGHT, SEGMENTS_TAKEN, match_segments, texel_scale_for)
from .params import MAPPINGS, PROJECTIONS  # noqa: F401
from .projections import box_frame, box_texels, spherical_uvs  # noqa: F401
from .segments import Segments  # noqa: F401

log = logging.getLogger("texfuse")


@dataclass
class MappingReport:
    """What ``map_texture`` did; ``to_dict()`` is JSON-serialisable.

    Attributes
    ----------
    mapping : str
        ``"segments"`` or ``"uv"``.
    texel_scale : float
        World units per texel side (s).
    cover_scale : float
        The scale at which the fused texture covers the mesh's area once
        (0 for ``mapping="uv"``); ``texel_scale / cover_scale`` is how much
        a matched segment is magnified beyond it.
    chart_paths : dict[str, int]
        How many charts took which path: ``segment`` (a matched segment's
        tile), ``cover`` (the fused texture at the cover scale, in a cover
        tile or, with ``seam_blend=0``, in tile 0), ``cover_fitted`` (the
        same, shrunk because the chart or its island is larger than the
        texture at the cover scale). Empty for ``mapping="uv"``.
    blended_edges : int
        Border edges (one per side) along which a tile was blended with the
        chart across (``seam_blend``).
    cover_tiles : int
        Tiles of the cover path (``seam_blend``): one per island of
        neighbouring unmatched charts with one box-projection axis.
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
        The UV projection ``mapping="uv"`` used: ``"mesh"`` (the mesh's own
        UVs), ``"box"``, ``"spherical"`` or ``"cylindrical"``, so that
        ``projection="auto"`` on a mesh without UVs shows ``"box"``; for
        ``mapping="segments"``, ``"box"`` (the unmatched charts').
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
    cover_scale: float = 0.0
    chart_paths: dict = field(default_factory=dict)
    blended_edges: int = 0
    cover_tiles: int = 0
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
            "cover_scale": float(self.cover_scale),
            "magnification": float(self.texel_scale / self.cover_scale) if self.cover_scale > 0 else None,
            "chart_paths": {k: int(v) for k, v in self.chart_paths.items()},
            "blended_edges": int(self.blended_edges),
            "cover_tiles": int(self.cover_tiles),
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


def check_parameters(**kwargs) -> MappingParams:
    """The :class:`~texfuse.params.MappingParams` of ``map_texture``'s keyword arguments (checked).

    Raises
    ------
    TexfuseError
        Naming the first bad or unknown parameter.
    """
    return MappingParams.from_kwargs("map_texture", **kwargs)


def map_texture(mesh, fusion_result, mapping="segments", *, charts="planar", chart_angle=30.0,
                texel_scale="auto", tol=2.0, max_magnification=2.0, projection="auto", padding=4,
                outside_color=None, exact_limit=EXACT_LIMIT, seam_blend=8, progress=None):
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
        World units per texel side s; see :func:`texel_scale_for`.
        ``"auto"`` makes typical charts and typical segments compatible,
        but never magnifies a segment more than ``max_magnification`` times
        beyond ``"cover"`` (the scale at which the fused texture covers the
        mesh's total area once).
    tol : float
        Area-ratio tolerance, > 1: compatible when chart area / segment
        world area is in [1/tol, tol].
    max_magnification : float
        >= 1; see ``texel_scale``. SPEC stage 6 has no such limit: on a
        low-poly mesh (a 12-face cube) its "auto" stretches a few small
        segments over whole faces. A large value gives SPEC's rule.
    projection : {"auto", "mesh", "spherical", "cylindrical", "box"}
        For ``mapping="uv"``: ``"mesh"`` keeps the mesh's UVs, ``"auto"``
        keeps them when present and uses ``"box"`` otherwise. Spherical and
        cylindrical are about the z axis through the bounding-box centre.
        For ``mapping="segments"`` unmatched charts always use box projection.
    padding : int
        Texels of padding around each atlas tile, >= 4 for
        ``mapping="segments"`` (SPEC), so bilinear sampling does not bleed
        between tiles: the fused texture around the tile's window, or with
        ``seam_blend=0`` the tile's edge texels repeated.
    outside_color : (3,) int or None
        None: a tile's texels around its segment come from the fused texture
        (clamped at the image border). A colour: texels outside the
        segment's mask get that colour.
    exact_limit : int
        Exact assignment while segments x charts <= this, else greedy.
    seam_blend : int
        Texels, for ``mapping="segments"`` without ``outside_color``: each
        tile is padded from the fused texture around it, and within this
        many texels of its chart's border it blends in the texture that the
        chart across the border shows there, so the colour is continuous
        across chart borders. 0: the paper's hard seams, tiles padded with
        their edge texels (SPEC, v0.1).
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
        With ``mapping="uv"`` it keeps the mesh's own per-corner normals
        (``mesh.normals``, when the mesh has them) of the kept faces.
    report : MappingReport
        Counts, the matched pairs, the unmatched segments and charts by
        reason (no partner within ``tol``; every compatible partner taken; a
        label with no pixels), the skipped faces by reason, and the atlas
        tiles (``report.tiles``).

    Raises
    ------
    TexfuseError
        A bad parameter, a fusion result whose labels do not fit its
        texture, a mesh with no usable face or with coordinates beyond
        float32's range (``geometry.MAX_MODEL_COORDINATE``: no glTF file
        could hold it), or an atlas over ``MAX_ATLAS_TEXELS``.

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

    Unmatched charts get the fused texture at the cover scale:
    box-projected, each chart along the main axis of its mean normal, the
    mesh's bounding-box centre on the texture's centre, so neighbouring
    charts of one projection axis are continuous. With ``seam_blend=0``
    they are projected into tile 0, each chart moved inside it when it
    reaches outside (and shrunk when larger than the texture). Otherwise
    every island of neighbouring unmatched charts with one projection axis
    is moved as a whole and gets a tile of its own (a "cover tile", the
    window of the fused texture it covers), so that its border texels can
    be blended too; tile 0 is then used by no face. SPEC says box projection
    into tile 0 and leaves the scale open; v0.1 fitted the mesh's bounding
    box into the texture.

    Seams (``seam_blend > 0``): every tile's texels within ``seam_blend``
    texels of its chart's border are blended with the fused texture where
    the chart across the border maps them (its mapping extended over this
    face by the affine map through the face's three corners, exact along
    the shared edge), half and half at the edge on both sides, fading to
    the tile's own texture: the colour is continuous across chart borders.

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

    if not isinstance(mesh, Mesh):
        raise TexfuseError(f"`mesh` must be a texfuse Mesh, got {type(mesh).__name__}")
    # its fields may have been changed since it was made: check them again, and work on that checked copy
    arrays = checked_arrays(mesh, "`mesh`", need_uvs=False)
    check_extent(arrays["vertices"], "`mesh`", MAX_MODEL_COORDINATE, "map")  # beyond about 1e77 the charts overflow
    mesh = Mesh(arrays["vertices"], arrays["faces"], uvs=arrays["uvs"], texture=arrays["texture"], name=mesh.name,
                normals=arrays["normals"])
    p = MappingParams(mapping=mapping, charts=charts, chart_angle=chart_angle, texel_scale=texel_scale, tol=tol,
                      max_magnification=max_magnification, projection=projection, padding=padding,
                      outside_color=outside_color, exact_limit=exact_limit, seam_blend=seam_blend)
    fused, labels = fusion_texture(fusion_result)
    progress = ensure(progress)
    timings = {}

    chart_set = _mesh_charts(mesh, p, progress, timings)
    if p.mapping == "uv":
        return _map_uv(mesh, fused, labels, chart_set, p, timings)
    return _map_segments(mesh, fused, labels, fusion_result, chart_set, p, timings, progress)


def fusion_texture(fusion_result):
    """The fused texture ``(H, W, 3) uint8`` and labels ``(H, W) int32`` of a fusion result, checked.

    A gray texture is repeated into three channels, alpha is dropped, and a
    float texture is rounded into 0..255.

    Raises
    ------
    TexfuseError
        No ``.fused`` or ``.labels``, a texture that is not an image, labels
        of another shape or that are not integers 0..R-1.
    """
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
    if fused.dtype != np.uint8:
        fused = np.clip(np.rint(fused), 0, 255).astype(np.uint8)
    return np.ascontiguousarray(fused[:, :, :3]), np.ascontiguousarray(labels, dtype=np.int32)


def _mesh_charts(mesh, p, progress, timings):
    """Stage 5 (one chart per face for ``mapping="uv"``); a mesh with no usable face is an error."""
    t0 = time.perf_counter()
    chart_set = compute_charts(mesh, "triangles" if p.mapping == "uv" else p.charts, p.chart_angle,
                               progress=progress)
    timings["charts"] = time.perf_counter() - t0
    if not (chart_set.face_chart >= 0).any():
        raise TexfuseError(f"`mesh` {mesh.name!r} has no usable face "
                           f"({chart_set.skipped_faces} of {len(mesh.faces)} skipped: {chart_set.skipped})")
    if chart_set.skipped_faces:
        log.info("mesh %s: %d faces skipped (%s)", mesh.name or "", chart_set.skipped_faces,
                 ", ".join(f"{k} {v}" for k, v in chart_set.skipped.items() if v))
    return chart_set


def _compact(mesh, valid, uvs):
    """The TexturedMesh parts of the valid faces only, unused vertices removed."""
    faces = mesh.faces[valid]
    used, inverse = compact_ids(faces.ravel())
    return mesh.vertices[used], inverse.reshape(faces.shape), uvs


def _map_uv(mesh, fused, labels, chart_set, p, timings):
    """``mapping="uv"``: the mesh's own UVs or a projection, onto the whole fused texture."""
    t0 = time.perf_counter()
    valid = chart_set.face_chart >= 0
    skipped = dict(chart_set.skipped)
    h, w = fused.shape[:2]
    used = resolve_projection(p.projection, mesh)
    if used == "mesh":  # faces whose own UVs are not finite are skipped like bad geometry
        bad_uv = valid & ~np.isfinite(mesh.uvs).all(axis=(1, 2))
        if bad_uv.any():
            skipped["non_finite_uv"] = int(bad_uv.sum())
            valid = valid & ~bad_uv
    texture = fused.copy()  # the textured mesh owns its texture
    if used == "mesh":
        uvs = mesh.uvs[valid]
    else:
        uvs, extra = projected_uvs(mesh.vertices[mesh.faces[valid]], used, h, w)
        if extra:
            texture = np.ascontiguousarray(np.concatenate([fused, fused[:, :extra]], axis=1))
    if used != p.projection:
        log.info("mesh %s: projection %s uses %s%s", mesh.name or "", p.projection, used,
                 "" if used == "mesh" else " (the mesh has no UVs of its own)")
    vertices, faces, uvs = _compact(mesh, valid, uvs)
    timings["uvs"] = time.perf_counter() - t0
    report = MappingReport(mapping="uv", texel_scale=0.0, segments=int(labels.max()) + 1,
                           charts=0, skipped_faces=skipped, assignment="none",
                           atlas_size=texture.shape[:2], projection=used, timings=timings, params=p.asdict())
    return TexturedMesh(vertices, faces, uvs, texture, **_own_normals(mesh, valid)), report


def _own_normals(mesh, valid) -> dict:
    """``{"normals": (F', 3, 3)}``: the mesh's own per-corner normals of the valid faces, for ``mapping="uv"``.

    Empty when ``TexturedMesh`` takes no normals; ``None`` when the mesh has
    none. (The segment mapping returns no normals: its charts carry new UVs,
    and the renderer and the exporters compute the normals.)
    """
    if "normals" not in {f.name for f in dataclasses.fields(TexturedMesh)}:
        return {}
    normals = getattr(mesh, "normals", None)
    return {"normals": None if normals is None else np.asarray(normals)[valid]}


def _map_segments(mesh, fused, labels, fusion_result, chart_set, p, timings, progress):
    """``mapping="segments"``: match segments to charts, build the atlas, make every corner's UV."""
    h, w = fused.shape[:2]
    valid = chart_set.face_chart >= 0
    with progress.stage("matching"):
        t0 = time.perf_counter()
        segs = segment_features(labels)
        segs.entropy = chosen_entropy(fusion_result, segs.count)
        matching = match_charts(segs, chart_set, p.texel_scale, p.tol, p.exact_limit, (h, w),
                                p.max_magnification)
        timings["matching"] = time.perf_counter() - t0

    with progress.stage("atlas"):
        t0 = time.perf_counter()
        face_chart = chart_set.face_chart[valid]
        corners = mesh.vertices[mesh.faces[valid]]                 # (N, 3, 3)
        outside = None if p.outside_color is None else np.rint(p.outside_color).astype(np.uint8)
        blend = p.seam_blend > 0 and outside is None
        matched = np.zeros(chart_set.count, dtype=bool)
        matched[matching.chart] = True
        borders = chart_borders(chart_set) if blend else None
        group = cover_islands(chart_set, matched, borders) if blend else None
        layout = layout_atlas(chart_set, segs, matching, corners, face_chart, (h, w), p.padding,
                              chart_group=group, cover_tiles=blend)
        atlas = fill_atlas(fused, labels, layout, outside, pad_from_texture=blend)
        blended = 0
        if blend:
            seams = seam_edges(chart_set, segs, layout, corners, np.flatnonzero(valid), borders, (h, w),
                               matching.texel_scale, p.seam_blend)
            blend_seams(atlas, fused, layout, *seams, p.seam_blend)
            blended = len(seams[0])
        uvs = atlas_uvs(layout, corners, face_chart, chart_set.normal[face_chart], (h, w))
        vertices, faces, uvs = _compact(mesh, valid, uvs)
        timings["atlas"] = time.perf_counter() - t0

    n_matched = len(matching.chart)
    fitted = 0
    if layout.cover is not None:
        fitted = int(np.isin(layout.chart_group, layout.cover.fitted).sum())
    paths = {"segment": n_matched, "cover": chart_set.count - n_matched - fitted, "cover_fitted": fitted}
    report = MappingReport(mapping="segments", texel_scale=matching.texel_scale, segments=segs.count,
                           charts=chart_set.count, cover_scale=matching.cover_scale, chart_paths=paths,
                           blended_edges=blended, cover_tiles=layout.cover_tiles,
                           matched=matching.pairs,
                           unmatched_segments=matching.unmatched_segments,
                           unmatched_charts=matching.unmatched_charts, skipped_faces=dict(chart_set.skipped),
                           assignment=matching.method, atlas_size=layout.shape, projection="box",
                           tiles=layout.tiles, timings=timings, params=p.asdict())
    return TexturedMesh(vertices, faces, uvs, atlas), report
