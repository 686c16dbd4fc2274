"""Segment -> chart matching (SPEC stage 6): the texel scale and a one-to-one assignment.

A segment of P pixels has the world area P s^2 at the texel scale s (world
units per texel side). It is compatible with a chart when the chart's area
over that world area is within [1/tol, tol]. The assignment first maximises
the number of matched pairs, then minimises the sum of
``|ln area ratio| + 0.25 |ln elongation ratio|``: exactly (a linear
assignment solver, with scipy's answers) while segments x charts is small,
else greedily.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import TexfuseError

#: the orientation term's weight in the matching cost
ORIENTATION_WEIGHT = 0.25
#: exact assignment while segments x charts is at most this
EXACT_LIMIT = 10**6

NO_COMPATIBLE_CHART = "no chart within the area tolerance"
CHARTS_TAKEN = "every compatible chart went to another segment"
NO_COMPATIBLE_SEGMENT = "no segment within the area tolerance"
SEGMENTS_TAKEN = "every compatible segment went to another chart"
EMPTY_SEGMENT = "the label has no pixels"


@dataclass
class Matching:
    """The matched segment-chart pairs and why the others are unmatched.

    Attributes
    ----------
    texel_scale : float
        s, world units per texel side.
    cover_scale : float
        The scale at which the fused texture covers the charts' total area once.
    segment, chart : (M,) int64
        The matched pairs, sorted by segment.
    ratio : (M,) float64
        Chart area / segment world area of each pair.
    method : str
        ``"exact"``, ``"greedy"`` or ``"none"`` (no segment or no chart).
    unmatched_segments, unmatched_charts : dict[str, list[int]]
        Reason -> indices.
    """

    texel_scale: float
    cover_scale: float
    segment: np.ndarray
    chart: np.ndarray
    ratio: np.ndarray
    method: str
    unmatched_segments: dict = field(default_factory=dict)
    unmatched_charts: dict = field(default_factory=dict)

    @property
    def magnification(self) -> float:
        """s / cover scale: how much larger a texel is on the surface than at the cover scale."""
        return self.texel_scale / self.cover_scale

    @property
    def pairs(self) -> list:
        """``[(segment, chart, area_ratio), ...]`` as Python numbers."""
        return [(int(a), int(b), float(r)) for a, b, r in zip(self.segment, self.chart, self.ratio)]


def texel_scale_for(texel_scale, chart_area, segment_area, total_area, image_shape,
                    max_magnification=None) -> float:
    """The texel scale s (world units per texel side), SPEC stage 6.

    ``"auto"``: s^2 = median chart area / median segment pixel area, but at
    most ``max_magnification`` times the cover scale when that is given;
    ``"cover"``: s^2 = total mesh area / (H W), the scale at which the
    texture covers the mesh's area once; a positive number: s itself.

    Examples
    --------
    >>> texel_scale_for("cover", [4.0] * 6, [16.0], 24.0, (64, 96))
    0.0625
    >>> texel_scale_for("auto", [4.0] * 6, [16.0], 24.0, (64, 96)), texel_scale_for(
    ...     "auto", [4.0] * 6, [16.0], 24.0, (64, 96), max_magnification=2.0)
    (0.5, 0.125)
    """
    if isinstance(texel_scale, str):
        cover = float(np.sqrt(total_area / (image_shape[0] * image_shape[1])))
        if texel_scale == "auto":
            s = float(np.sqrt(np.median(chart_area) / np.median(segment_area)))
            return s if max_magnification is None else min(s, float(max_magnification) * cover)
        if texel_scale == "cover":
            return cover
        raise TexfuseError(f"`texel_scale` must be 'auto', 'cover' or a positive number, got {texel_scale!r}")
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
        :func:`linear_sum_assignment` (the same pairs as scipy's) with
        incompatible pairs priced out. ``"greedy"``: segments, largest first, each take the free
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


def linear_sum_assignment(cost: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The least-cost assignment of rows to columns: the same (rows, cols) as ``scipy.optimize.linear_sum_assignment``.

    ``cost`` is a finite (n, m) float array; min(n, m) pairs are returned,
    sorted by row. (A numba kernel, ``_kernels.mapping.min_cost_assignment``,
    that makes scipy's choices between equal costs; it saves importing
    ``scipy.optimize``, 0.2-0.4 s of every run's start.)
    """
    from ._kernels.mapping import min_cost_assignment

    cost = np.asarray(cost, dtype=np.float64)
    if cost.size == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    tall = cost.shape[0] > cost.shape[1]
    wide = np.ascontiguousarray(cost.T if tall else cost)
    if not np.all(np.isfinite(wide)):
        raise TexfuseError("the assignment's costs must be finite")
    col_of_row = np.empty(wide.shape[0], dtype=np.int64)
    if not min_cost_assignment(wide, col_of_row):
        raise TexfuseError("the assignment has no finite solution")
    if tall:  # rows of ``wide`` are the columns: sort the pairs by their row
        order = np.argsort(col_of_row)
        return col_of_row[order], order.astype(np.int64)
    return np.arange(wide.shape[0], dtype=np.int64), col_of_row


def unmatched_reasons(log_a, log_b, matched_a, log_tol, none_reason, taken_reason) -> dict:
    """Reason -> indices of the items of ``a`` left unmatched.

    An item is compatible with some item of ``b`` when their log areas are
    within ``log_tol`` (found by a sorted search); unmatched items with no
    compatible partner get ``none_reason``, the others ``taken_reason``.
    """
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


def match_charts(segs, chart_set, texel_scale, tol, exact_limit, image_shape,
                 max_magnification=None) -> Matching:
    """Match the segments of a fused texture to the charts of a mesh (SPEC stage 6).

    Parameters
    ----------
    segs : Segments
        From :func:`texfuse.segments.segment_features`; labels with no
        pixels are never matched.
    chart_set : Charts
        From :func:`texfuse.charts.compute_charts`.
    texel_scale : "auto", "cover" or float
        See :func:`texel_scale_for`.
    tol : float
        Area-ratio tolerance, > 1.
    exact_limit : int
        Exact assignment while segments x charts is at most this.
    image_shape : (int, int)
        Height and width of the fused texture.
    max_magnification : float, optional
        ``texel_scale="auto"`` is at most this many times the cover scale.

    Returns
    -------
    Matching
    """
    present = segs.area > 0
    total = chart_set.area.sum()
    s = texel_scale_for(texel_scale, chart_set.area, segs.area[present], total, image_shape, max_magnification)
    cover = texel_scale_for("cover", None, None, total, image_shape)
    seg_world = segs.area * s * s
    ids = np.flatnonzero(present)
    seg_i, chart_j, method = match_segments(seg_world[ids], segs.elongation[ids], chart_set.area,
                                            chart_set.elongation, tol, exact_limit)
    seg_i = ids[seg_i]
    ratio = chart_set.area[chart_j] / seg_world[seg_i]
    log_tol = float(np.log(tol)) * (1 + 1e-12)
    unmatched_segments = unmatched_reasons(np.log(seg_world[ids]), np.log(chart_set.area),
                                           np.searchsorted(ids, seg_i), log_tol,
                                           NO_COMPATIBLE_CHART, CHARTS_TAKEN)
    unmatched_segments = {k: ids[np.asarray(v, dtype=np.int64)].tolist() for k, v in unmatched_segments.items()}
    if not present.all():
        unmatched_segments[EMPTY_SEGMENT] = np.flatnonzero(~present).tolist()
    unmatched_charts = unmatched_reasons(np.log(chart_set.area), np.log(seg_world[ids]), chart_j, log_tol,
                                         NO_COMPATIBLE_SEGMENT, SEGMENTS_TAKEN)
    return Matching(texel_scale=s, cover_scale=cover, segment=seg_i, chart=chart_j, ratio=ratio, method=method,
                    unmatched_segments=unmatched_segments, unmatched_charts=unmatched_charts)
