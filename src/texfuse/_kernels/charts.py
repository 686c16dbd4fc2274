"""Kernels of stage 5 (mesh charts): face geometry, duplicate faces and the edge adjacency (by
counting sorts), region growing over edge-adjacent faces, feature sums and frames."""

import numpy as np

from . import empty, leafjit, least, most, ngjit


@ngjit
def grow_planar_charts(nbr_ptr, nbr_idx, normals, valid, cos_limit, face_chart, queue):
    """Grow planar charts by breadth-first search; return the chart count.

    Charts are seeded in face order. A face joins the chart of a neighbour
    when it is valid, still unassigned, and its unit normal is within the
    angle of the chart's seed normal (``dot >= cos_limit``).

    Parameters
    ----------
    nbr_ptr : (F + 1,) int64
        CSR row pointers of the face adjacency.
    nbr_idx : (E,) int64
        CSR neighbour face indices.
    normals : (F, 3) float64
        Unit face normals.
    valid : (F,) bool
        Faces that may belong to a chart.
    cos_limit : float
        Cosine of ``chart_angle``.
    face_chart : (F,) int64
        Output, filled with -1 by the caller; chart of each face.
    queue : (F,) int64
        Work space.
    """
    n_faces = face_chart.shape[0]
    n_charts = 0
    for seed in range(n_faces):
        if not valid[seed] or face_chart[seed] >= 0:
            continue
        sx = normals[seed, 0]
        sy = normals[seed, 1]
        sz = normals[seed, 2]
        face_chart[seed] = n_charts
        head = 0
        tail = 0
        queue[tail] = seed
        tail += 1
        while head < tail:
            f = queue[head]
            head += 1
            for k in range(nbr_ptr[f], nbr_ptr[f + 1]):
                g = nbr_idx[k]
                if face_chart[g] >= 0 or not valid[g]:
                    continue
                if normals[g, 0] * sx + normals[g, 1] * sy + normals[g, 2] * sz >= cos_limit:
                    face_chart[g] = n_charts
                    queue[tail] = g
                    tail += 1
        n_charts += 1
    return n_charts


@ngjit
def chart_sums(corners, cross, area, chart, c_area, c_cross, c_centre, c_lo, c_hi, face_count):
    """First pass of the chart features: per-chart sums, minima and maxima.

    Parameters
    ----------
    corners : (N, 3, 3) float64
    cross : (N, 3) float64
        Doubled-area normals.
    area : (N,) float64
    chart : (N,) int64
    c_area : (C,) float64
        Output: sum of face areas.
    c_cross : (C, 3) float64
        Output: sum of ``cross``.
    c_centre : (C, 3) float64
        Output: sum of area x face centroid.
    c_lo, c_hi : (C, 3) float64
        Output, filled with +inf / -inf by the caller: corner bounds.
    face_count : (C,) int64
        Output, zeros from the caller.
    """
    for f in range(chart.shape[0]):
        c = chart[f]
        a = area[f]
        c_area[c] += a
        face_count[c] += 1
        for k in range(3):
            c_cross[c, k] += cross[f, k]
            c_centre[c, k] += a * (corners[f, 0, k] + corners[f, 1, k] + corners[f, 2, k]) / 3.0
            for i in range(3):
                c_lo[c, k] = least(c_lo[c, k], corners[f, i, k])  # (the same as `if x < lo: lo = x`, NaN too)
                c_hi[c, k] = most(c_hi[c, k], corners[f, i, k])


@ngjit
def project(corners, f, i, origin, e1, e2, c):
    """Corner i of face f in chart c's plane: its (e1, e2) coordinates about ``origin[c]``."""
    a = 0.0
    b = 0.0
    for k in range(3):
        d = corners[f, i, k] - origin[c, k]
        a += d * e1[c, k]
        b += d * e2[c, k]
    return a, b


@ngjit
def footprint_moments(corners, area, chart, centre, t1, t2, moments):
    """Second pass: area-weighted first and second moments of the projected faces.

    For a triangle with projected corners q_i and area A the integral of
    q q^T is A / 12 (sum q_i q_i^T + s s^T) with s = sum q_i, and the
    integral of q is A s / 3.

    Parameters
    ----------
    corners : (N, 3, 3) float64
    area : (N,) float64
    chart : (N,) int64
    centre : (C, 3) float64
        Projection origin of each chart.
    t1, t2 : (C, 3) float64
        In-plane basis of each chart.
    moments : (C, 5) float64
        Output, zeros from the caller: sums of m1, m2, m11, m22, m12.
    """
    for f in range(chart.shape[0]):
        c = chart[f]
        s1 = 0.0
        s2 = 0.0
        q11 = 0.0
        q22 = 0.0
        q12 = 0.0
        for i in range(3):
            a, b = project(corners, f, i, centre, t1, t2, c)
            s1 += a
            s2 += b
            q11 += a * a
            q22 += b * b
            q12 += a * b
        w = area[f] / 12.0
        moments[c, 0] += area[f] * s1 / 3.0
        moments[c, 1] += area[f] * s2 / 3.0
        moments[c, 2] += w * (q11 + s1 * s1)
        moments[c, 3] += w * (q22 + s2 * s2)
        moments[c, 4] += w * (q12 + s1 * s2)


@ngjit
def footprint_bounds(corners, chart, origin, e1, e2, lo, hi):
    """Third pass: bounding box of each chart's corners in its (e1, e2) frame.

    Parameters
    ----------
    corners : (N, 3, 3) float64
    chart : (N,) int64
    origin, e1, e2 : (C, 3) float64
    lo, hi : (C, 2) float64
        Output, filled with +inf / -inf by the caller.
    """
    for f in range(chart.shape[0]):
        c = chart[f]
        for i in range(3):
            a, b = project(corners, f, i, origin, e1, e2, c)
            lo[c, 0] = least(lo[c, 0], a)
            lo[c, 1] = least(lo[c, 1], b)
            hi[c, 0] = most(hi[c, 0], a)
            hi[c, 1] = most(hi[c, 1], b)


@leafjit
def _norm(x, c):
    """The length of ``x[c]`` (3,), summed as numpy's ``linalg.norm(axis=1)`` does: sqrt((x0^2 + x1^2) + x2^2)."""
    return np.sqrt((x[c, 0] * x[c, 0] + x[c, 1] * x[c, 1]) + x[c, 2] * x[c, 2])


@leafjit
def _cross(a, b, c, out):
    """``out[c] = a[c] x b[c]``, each component a product minus a product (as ``np.cross``)."""
    out[c, 0] = a[c, 1] * b[c, 2] - a[c, 2] * b[c, 1]
    out[c, 1] = a[c, 2] * b[c, 0] - a[c, 0] * b[c, 2]
    out[c, 2] = a[c, 0] * b[c, 1] - a[c, 1] * b[c, 0]


@ngjit
def chart_frames(normal, t1, t2):
    """Unit normals and a fixed in-plane basis: in place ``normal /= max(|normal|, 1e-300)``; ``t1`` the
    unit ``axis x normal`` for the coordinate axis least aligned with the normal (the first of equal
    ones), ``t2 = normal x t1``.

    Parameters
    ----------
    normal : (C, 3) float64
        Input and output.
    t1, t2 : (C, 3) float64
        Output.
    """
    for c in range(normal.shape[0]):
        length = most(_norm(normal, c), 1e-300)
        for k in range(3):
            normal[c, k] = normal[c, k] / length
        axis = 0  # the least aligned
        for k in range(1, 3):
            if abs(normal[c, k]) < abs(normal[c, axis]):
                axis = k
        a0 = 1.0 if axis == 0 else 0.0
        a1 = 1.0 if axis == 1 else 0.0
        a2 = 1.0 if axis == 2 else 0.0
        t1[c, 0] = a1 * normal[c, 2] - a2 * normal[c, 1]
        t1[c, 1] = a2 * normal[c, 0] - a0 * normal[c, 2]
        t1[c, 2] = a0 * normal[c, 1] - a1 * normal[c, 0]
        length = most(_norm(t1, c), 1e-300)
        for k in range(3):
            t1[c, k] = t1[c, k] / length
        _cross(normal, t1, c, t2)


@ngjit
def chart_axes(normal, t1, t2, cos_phi, sin_phi, c1, c2, centre, e1, e2, origin):
    """``e1 = cos_phi t1 + sin_phi t2``, ``e2 = normal x e1`` and ``origin = centre + c1 t1 + c2 t2`` per chart.

    Parameters
    ----------
    normal, t1, t2, centre : (C, 3) float64
    cos_phi, sin_phi, c1, c2 : (C,) float64
    e1, e2, origin : (C, 3) float64
        Output.
    """
    for c in range(normal.shape[0]):
        for k in range(3):
            e1[c, k] = cos_phi[c] * t1[c, k] + sin_phi[c] * t2[c, k]
            origin[c, k] = centre[c, k] + c1[c] * t1[c, k] + c2[c] * t2[c, k]
        _cross(normal, e1, c, e2)


@leafjit
def _counting_sort(key, items, out, count):
    """``out``: ``items`` stably sorted by ``key[item]`` (ids 0..len(count)-2); ``count`` is work space."""
    count[:] = 0
    for t in range(items.shape[0]):
        count[key[items[t]] + 1] += 1
    for v in range(count.shape[0] - 1):
        count[v + 1] += count[v]
    for t in range(items.shape[0]):
        k = key[items[t]]
        out[count[k]] = items[t]
        count[k] += 1


@ngjit
def sort_edges(welded_faces, ids, n_ids, count, order, lower, higher):
    """The edges of faces ``ids`` in order of their (lower, higher) welded vertex ids; return the number of
    edges shared by two different faces (each pair of neighbours along the order once).

    Edge 3 n + k of face ``ids[n]`` runs from its corner k to corner k + 1.
    Two stable counting sorts (by the higher id, then by the lower): the
    order of ``argsort(lower * n_ids + higher, kind="stable")``, in
    O(edges + n_ids).

    Parameters
    ----------
    welded_faces : (F, 3) int64
    ids : (N,) int64
    n_ids : int
        More than every welded id.
    count : (n_ids + 1,) int64
        Work space.
    order : (3 N,) int64
        Output: the edges, sorted.
    lower, higher : (3 N,) int64
        Output: the sorted edges' lower and higher welded ids (work space on the way).
    """
    m = 3 * ids.shape[0]
    for n in range(ids.shape[0]):
        for k in range(3):
            a, b = welded_faces[ids[n], k], welded_faces[ids[n], (k + 1) % 3]
            lower[3 * n + k], higher[3 * n + k] = least(a, b), most(a, b)
    edges = empty(m, np.int64)
    for t in range(m):
        edges[t] = t
    by_higher = empty(m, np.int64)
    _counting_sort(higher, edges, by_higher, count)
    _counting_sort(lower, by_higher, order, count)
    for t in range(m):  # the keys in sorted order
        e = order[t]
        a, b = welded_faces[ids[e // 3], e % 3], welded_faces[ids[e // 3], (e % 3 + 1) % 3]
        lower[t], higher[t] = least(a, b), most(a, b)
    shared = 0
    for t in range(m - 1):
        if lower[t] == lower[t + 1] and higher[t] == higher[t + 1] and order[t] // 3 != order[t + 1] // 3:
            shared += 1
    return shared


@ngjit
def link_edges(ids, order, lower, higher, nbr_ptr, nbr_idx, nbr_corner):
    """The CSR adjacency of faces along the edges sorted by :func:`sort_edges`.

    Every two neighbours along ``order`` with the same edge and different
    faces f, g link f -> g and g -> f; each face's links are in the order of
    ``argsort(concatenate([src, dst]), kind="stable")`` over the pairs in
    order (a stable counting sort by face).

    Parameters
    ----------
    ids : (N,) int64
    order, lower, higher : (3 N,) int64
        From :func:`sort_edges`.
    nbr_ptr : (F + 1,) int64
        Output, zeros from the caller.
    nbr_idx, nbr_corner : (2 P,) int64
        Output, P the count :func:`sort_edges` returned.
    """
    m = order.shape[0]
    for sweep in range(3):  # 0: count the links of each face, 1: place the src -> dst, 2: the dst -> src links
        for t in range(m - 1):
            if lower[t] != lower[t + 1] or higher[t] != higher[t + 1] or order[t] // 3 == order[t + 1] // 3:
                continue
            fe, ke = ids[order[t] // 3], order[t] % 3
            fg, kg = ids[order[t + 1] // 3], order[t + 1] % 3
            if sweep == 0:
                nbr_ptr[fe + 1] += 1
                nbr_ptr[fg + 1] += 1
            elif sweep == 1:
                nbr_idx[nbr_ptr[fe]] = fg
                nbr_corner[nbr_ptr[fe]] = ke
                nbr_ptr[fe] += 1
            else:
                nbr_idx[nbr_ptr[fg]] = fe
                nbr_corner[nbr_ptr[fg]] = kg
                nbr_ptr[fg] += 1
        if sweep == 0:  # nbr_ptr[f]: the start of face f's links, then (a cursor) the end after the sweeps
            for f in range(nbr_ptr.shape[0] - 1):
                nbr_ptr[f + 1] += nbr_ptr[f]
    for f in range(nbr_ptr.shape[0] - 1, 0, -1):  # back to the starts
        nbr_ptr[f] = nbr_ptr[f - 1]
    nbr_ptr[0] = 0


@ngjit
def repeated_faces(welded_faces, ids, n_ids, count, duplicate):
    """Mark every face of ``ids`` whose three welded vertices (in any order) an earlier one of ``ids`` has.

    The faces are sorted by their sorted vertex triple (three stable
    counting sorts, O(faces + n_ids)), so equal triples end up next to each
    other in face order; all but the first are duplicates.

    Parameters
    ----------
    welded_faces : (F, 3) int64
    ids : (N,) int64
    n_ids : int
        More than every welded id.
    count : (n_ids + 1,) int64
        Work space.
    duplicate : (F,) bool
        Output, False from the caller.
    """
    n = ids.shape[0]
    key = empty((3, n), np.int64)  # the sorted triples
    for t in range(n):
        a, b, c = welded_faces[ids[t], 0], welded_faces[ids[t], 1], welded_faces[ids[t], 2]
        lo, hi = least(least(a, b), c), most(most(a, b), c)
        key[0, t], key[1, t], key[2, t] = lo, a + b + c - lo - hi, hi
    order = empty(n, np.int64)
    for t in range(n):
        order[t] = t
    other = empty(n, np.int64)
    _counting_sort(key[2], order, other, count)
    _counting_sort(key[1], other, order, count)
    _counting_sort(key[0], order, other, count)
    for t in range(1, n):
        p, q = other[t - 1], other[t]
        if key[0, p] == key[0, q] and key[1, p] == key[1, q] and key[2, p] == key[2, q]:
            duplicate[ids[q]] = True


@ngjit
def footprint(points, chart, origin, e1, e2, out):
    """``out[n]``: point n in the (e1, e2) frame of chart ``chart[n]`` about its origin.

    The dot products sum as numpy's ``einsum("ij,ij->i")`` does, (x + z) + y,
    so the coordinates are the same bits.

    Parameters
    ----------
    points : (N, 3) float64
    chart : (N,) int64
    origin, e1, e2 : (C, 3) float64
    out : (N, 2) float64
        Output.
    """
    for n in range(points.shape[0]):
        c = chart[n]
        dx, dy, dz = points[n, 0] - origin[c, 0], points[n, 1] - origin[c, 1], points[n, 2] - origin[c, 2]
        out[n, 0] = (dx * e1[c, 0] + dz * e1[c, 2]) + dy * e1[c, 1]
        out[n, 1] = (dx * e2[c, 0] + dz * e2[c, 2]) + dy * e2[c, 1]
