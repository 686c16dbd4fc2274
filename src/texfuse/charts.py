"""Stage 5: mesh charts (groups of faces) and their features.

A chart is a connected set of faces: the paper's "suitable triangle" when
``method="triangles"`` (every face its own chart), or a near-planar patch
grown over edge-adjacent faces when ``method="planar"`` (the default).
Each chart has the features the paper matches segments by: its 3D area, its
direction (mean normal), its extents along x, y and z ("max length in all 3
directions") and its face count ("complexity"), plus the footprint on its
mean plane that stage 6 lays onto a segment.

Faces with non-finite vertices, zero area, or the same three (welded)
vertices as an earlier face are skipped and counted, never a crash.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import TexfuseError
from .geometry import face_checks
from .mesh import Mesh
from .params import CHART_METHODS

#: chart methods
#: elongations are capped here (a footprint with no width)
MAX_ELONGATION = 1e6


@dataclass
class Charts:
    """The charts of a mesh and their features (SPEC stage 5).

    Attributes
    ----------
    face_chart : (F,) int64
        Chart of every face, -1 for a skipped face.
    skipped : dict[str, int]
        Skipped faces by reason: ``non_finite``, ``zero_area``, ``duplicate``.
    area : (C,) float64
        3D area of each chart.
    normal : (C, 3) float64
        Unit area-weighted mean normal (the chart's "direction").
    extents : (C, 3) float64
        Size of the chart's bounding box along x, y and z.
    face_count : (C,) int64
        Number of faces (the chart's "complexity").
    origin : (C, 3) float64
        Footprint centroid, a point on the chart's mean plane.
    e1, e2 : (C, 3) float64
        Footprint basis: e1 its principal axis, ``(e1, e2, normal)``
        right-handed, so ``e2 = normal x e1``.
    elongation : (C,) float64
        sqrt(major / minor eigenvalue) of the footprint's second moments,
        >= 1, capped at ``MAX_ELONGATION``.
    footprint_min, footprint_max : (C, 2) float64
        Bounding box of the chart's vertices in (e1, e2) coordinates about
        ``origin``.
    method : str
    chart_angle : float
    welded : (F, 3) int64 or None
        Every face's corners as welded vertex ids (vertices at one position
        share an id), so that faces across a UV seam still share their edge.
    adjacency : (nbr_ptr, nbr_idx, nbr_corner) or None
        The faces' edge adjacency (:func:`edge_adjacency`), when it was made.
    """

    face_chart: np.ndarray
    skipped: dict
    area: np.ndarray
    normal: np.ndarray
    extents: np.ndarray
    face_count: np.ndarray
    origin: np.ndarray
    e1: np.ndarray
    e2: np.ndarray
    elongation: np.ndarray
    footprint_min: np.ndarray
    footprint_max: np.ndarray
    method: str = "planar"
    chart_angle: float = 30.0
    params: dict = field(default_factory=dict)
    welded: np.ndarray | None = None
    adjacency: tuple | None = None

    @property
    def count(self) -> int:
        """Number of charts C."""
        return int(self.area.shape[0])

    @property
    def skipped_faces(self) -> int:
        """Total number of skipped faces."""
        return int(sum(self.skipped.values()))

    def footprint(self, points: np.ndarray, chart: np.ndarray) -> np.ndarray:
        """(N, 2) coordinates of 3D ``points (N, 3)`` in the (e1, e2) frame of ``chart (N,)``."""
        from ._kernels.charts import footprint

        out = np.empty((len(points), 2))
        footprint(np.asarray(points, dtype=np.float64), np.asarray(chart, dtype=np.int64), self.origin, self.e1,
                  self.e2, out)
        return out


def edge_adjacency(welded_faces: np.ndarray, valid: np.ndarray):
    """CSR adjacency of valid faces that share an edge (on welded vertices).

    An edge shared by more than two faces (non-manifold) links them in a
    chain, in face order, so they stay connected.

    Parameters
    ----------
    welded_faces : (F, 3) int64
        Faces on welded vertex ids.
    valid : (F,) bool

    Returns
    -------
    nbr_ptr : (F + 1,) int64
    nbr_idx : (E,) int64
        Neighbour ``nbr_idx[j]`` of face f (``nbr_ptr[f] <= j < nbr_ptr[f + 1]``)
        shares f's edge from corner ``nbr_corner[j]`` to the next corner.
    nbr_corner : (E,) int64
    """
    from ._kernels.charts import link_edges, sort_edges

    welded_faces = np.ascontiguousarray(welded_faces, dtype=np.int64)
    n_faces = welded_faces.shape[0]
    ids = np.flatnonzero(valid).astype(np.int64)
    n_ids = int(welded_faces.max(initial=0)) + 1
    order, lower, higher = (np.empty(3 * len(ids), dtype=np.int64) for _ in range(3))
    shared = sort_edges(welded_faces, ids, n_ids, np.empty(n_ids + 1, dtype=np.int64), order, lower, higher)
    nbr_ptr = np.zeros(n_faces + 1, dtype=np.int64)
    nbr_idx = np.empty(2 * shared, dtype=np.int64)
    nbr_corner = np.empty(2 * shared, dtype=np.int64)
    link_edges(ids, order, lower, higher, nbr_ptr, nbr_idx, nbr_corner)
    return nbr_ptr, nbr_idx, nbr_corner


def chart_borders(chart_set: Charts):
    """The edges between charts: every valid face's edge that another chart's face shares.

    Parameters
    ----------
    chart_set : Charts
        From :func:`compute_charts` (its ``adjacency``, or ``welded`` to make it).

    Returns
    -------
    face, corner, other : (B,) int64
        Face ``face``'s edge from corner ``corner`` to corner ``(corner + 1) % 3``
        is shared (on welded vertices) by face ``other`` of another chart.
        Each border edge appears once from each side. On an edge of more
        than two faces, the faces are linked in a chain in face order (as
        in :func:`edge_adjacency`).
    """
    if chart_set.adjacency is None:
        chart_set.adjacency = edge_adjacency(chart_set.welded, chart_set.face_chart >= 0)
    nbr_ptr, nbr_idx, nbr_corner = chart_set.adjacency
    face = np.repeat(np.arange(len(nbr_ptr) - 1, dtype=np.int64), np.diff(nbr_ptr))
    border = chart_set.face_chart[face] != chart_set.face_chart[nbr_idx]
    return face[border], nbr_corner[border], nbr_idx[border]


def check_chart_parameters(method="planar", chart_angle=30.0) -> float:
    """Check the chart method and angle; return the angle as a float (degrees)."""
    from .params import MappingParams, check_value

    check_value(MappingParams, "charts", method)
    return check_value(MappingParams, "chart_angle", chart_angle)


def compute_charts(mesh: Mesh, method: str = "planar", chart_angle: float = 30.0, progress=None) -> Charts:
    """Group the faces of ``mesh`` into charts and compute their features (SPEC stage 5).

    Parameters
    ----------
    mesh : Mesh
        Vertices (V, 3), faces (F, 3). Not modified.
    method : {"planar", "triangles"}
        ``"planar"`` grows charts, seeded in face order, over edge-adjacent
        faces (vertices welded by position) whose normals stay within
        ``chart_angle`` of the seed face's normal; ``"triangles"`` makes
        every face a chart.
    chart_angle : float
        Degrees, in [0, 180].
    progress : optional
        A ``texfuse.progress`` object.

    Returns
    -------
    Charts

    Notes
    -----
    Skipped faces (checked in this order): a non-finite corner; zero area;
    the same welded vertex triple as an earlier face (either orientation),
    the first one kept. They get chart -1 and are counted in ``skipped``.

    The footprint frame: the chart's vertices are projected onto the plane
    through its area-weighted centroid with normal ``normal``; the second
    moments of the projected faces (each weighted by its 3D area) give the
    principal axis e1 (angle in (-90, 90] degrees from a fixed in-plane axis
    made from ``normal``, so the choice is deterministic) and the elongation.

    Examples
    --------
    >>> from texfuse.mesh import primitive
    >>> charts = compute_charts(primitive("cube"))
    >>> charts.count, charts.area.round(6).tolist()
    (6, [4.0, 4.0, 4.0, 4.0, 4.0, 4.0])
    """
    from .progress import ensure
    from ._kernels.charts import grow_planar_charts

    # validate
    chart_angle = check_chart_parameters(method, chart_angle)
    if not isinstance(mesh, Mesh):
        raise TexfuseError(f"`mesh` must be a texfuse Mesh, got {type(mesh).__name__}")
    progress = ensure(progress)

    with progress.stage("charts"):
        # coerce
        vertices = np.ascontiguousarray(mesh.vertices, dtype=np.float64)
        faces = np.ascontiguousarray(mesh.faces, dtype=np.int64)
        n_faces = faces.shape[0]
        corners, cross, area, welded, valid, skipped = face_checks(vertices, faces)

        normals = np.zeros((n_faces, 3))
        normals[valid] = cross[valid] / (2.0 * area[valid, None])

        # allocate + kernel
        face_chart = np.full(n_faces, -1, dtype=np.int64)
        adjacency = None
        if method == "triangles":
            face_chart[valid] = np.arange(int(valid.sum()))
            count = int(valid.sum())
        else:
            adjacency = edge_adjacency(welded, valid)
            nbr_ptr, nbr_idx = adjacency[:2]
            queue = np.empty(n_faces, dtype=np.int64)
            cos_limit = np.cos(np.deg2rad(chart_angle)) - 1e-12
            count = int(grow_planar_charts(nbr_ptr, nbr_idx, normals, valid, cos_limit, face_chart, queue))

        features = chart_features(corners[valid], np.ascontiguousarray(cross[valid]), area[valid],
                                  face_chart[valid], count)
    return Charts(face_chart=face_chart, skipped=skipped, method=method, chart_angle=chart_angle,
                  params={"charts": method, "chart_angle": chart_angle}, welded=welded, adjacency=adjacency,
                  **features)


def chart_features(corners, cross, area, chart, count):
    """Features of ``count`` charts from their valid faces.

    Parameters
    ----------
    corners : (N, 3, 3) float64
    cross : (N, 3) float64
        Doubled-area normal vectors.
    area : (N,) float64
    chart : (N,) int64
        Chart of each face, 0..count-1; every chart has a face.
    count : int

    Returns
    -------
    dict
        The feature fields of :class:`Charts`.
    """
    from ._kernels.charts import chart_axes, chart_frames, chart_sums, footprint_bounds, footprint_moments

    corners = np.ascontiguousarray(corners, dtype=np.float64)
    c_area = np.zeros(count)
    normal = np.zeros((count, 3))
    centre = np.zeros((count, 3))
    lo = np.full((count, 3), np.inf)
    hi = np.full((count, 3), -np.inf)
    face_count = np.zeros(count, dtype=np.int64)
    chart_sums(corners, cross, area, chart, c_area, normal, centre, lo, hi, face_count)
    extents = hi - lo
    safe_area = np.maximum(c_area, 1e-300)
    centre /= safe_area[:, None]

    length = np.linalg.norm(normal, axis=1)
    flat = length <= 1e-12 * safe_area  # normals cancel (not within a planar chart): the first face's
    if flat.any():
        first = np.full(count, -1, dtype=np.int64)
        first[chart[::-1]] = np.arange(len(chart))[::-1]
        normal[flat] = cross[first[flat]]
    # unit normals and a fixed in-plane basis (t1, t2) from each: t1 = normalise(axis x normal) for the
    # coordinate axis least aligned with the normal, t2 = normal x t1
    t1, t2 = np.empty((count, 3)), np.empty((count, 3))
    chart_frames(normal, t1, t2)

    moments = np.zeros((count, 5))
    footprint_moments(corners, area, chart, centre, t1, t2, moments)
    m = moments / safe_area[:, None]
    c1, c2 = m[:, 0], m[:, 1]
    phi, elongation = principal_axis(m[:, 2] - c1 * c1, m[:, 3] - c2 * c2, m[:, 4] - c1 * c2)

    e1, e2, origin = np.empty((count, 3)), np.empty((count, 3)), np.empty((count, 3))
    chart_axes(normal, t1, t2, np.cos(phi), np.sin(phi), np.ascontiguousarray(c1), np.ascontiguousarray(c2), centre,
               e1, e2, origin)
    fmin = np.full((count, 2), np.inf)
    fmax = np.full((count, 2), -np.inf)
    footprint_bounds(corners, chart, origin, e1, e2, fmin, fmax)
    return {"area": c_area, "normal": normal, "extents": extents, "face_count": face_count,
            "origin": origin, "e1": e1, "e2": e2, "elongation": elongation,
            "footprint_min": fmin, "footprint_max": fmax}


def principal_axis(cxx, cyy, cxy):
    """Angle and elongation of 2 x 2 second-moment matrices.

    Parameters
    ----------
    cxx, cyy, cxy : (N,) float64
        Central second moments.

    Returns
    -------
    angle : (N,) float64
        Radians in (-pi/2, pi/2], of the major axis from the first axis toward
        the second.
    elongation : (N,) float64
        sqrt(major / minor eigenvalue), >= 1, capped at ``MAX_ELONGATION``.
    """
    angle = 0.5 * np.arctan2(2.0 * cxy, cxx - cyy)
    angle = np.where(angle <= -np.pi / 2, angle + np.pi, angle)
    mean = 0.5 * (cxx + cyy)
    radius = np.hypot(0.5 * (cxx - cyy), cxy)
    major, minor = mean + radius, np.maximum(mean - radius, 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        elongation = np.sqrt(major / minor)
    elongation = np.where(np.isfinite(elongation), elongation, MAX_ELONGATION)
    return angle, np.clip(elongation, 1.0, MAX_ELONGATION)
