"""Numba kernels of mesh geometry (``texfuse.geometry``)."""

import numpy as np

from . import empty, leafjit, most, ngjit


@ngjit
def weld_kernel(bits, group):
    """Group vertices with bit-identical positions (an open-addressing hash).

    Parameters
    ----------
    bits : (V, 3) int64
        The float64 positions (with -0.0 made 0.0) viewed as integers; V < 2^31.
    group : (V,) int64, output
        Group id of each vertex, 0..G-1 in order of first appearance.

    Returns
    -------
    int
        G, the number of distinct positions.
    """
    n = bits.shape[0]
    size = 16  # power of two; int64 products wrap, which is fine for a hash
    while size < 2 * n:
        size *= 2
    # slot -> first vertex k with that position and 32 bits of its hash, as k << 32 | tag: most probes
    # of a slot held by another position end at the tag, without reading that vertex's position
    table = empty(size, np.int64)
    table[:] = -1
    count = 0
    for i in range(n):
        h = (bits[i, 0] * 0x1E3779B97F4A7C15) ^ (bits[i, 1] * 0x42B2AE3D27D4EB4F) ^ (bits[i, 2] * 0x165667B19E3779F9)
        h ^= h >> 29
        slot = h & (size - 1)
        tag = (h >> 32) & 0xFFFFFFFF
        while True:
            entry = table[slot]
            if entry < 0:
                table[slot] = (i << 32) | tag
                group[i] = count
                count += 1
                break
            k = entry >> 32
            if (entry & 0xFFFFFFFF) == tag and bits[k, 0] == bits[i, 0] and bits[k, 1] == bits[i, 1] \
                    and bits[k, 2] == bits[i, 2]:
                group[i] = group[k]
                break
            slot = (slot + 1) & (size - 1)
    return count


@ngjit
def face_normals_range(lo, hi, vertices, faces, uvs, cross, face_n, face_ok, finite):
    """Cross products, unit normals (right-hand rule) and drawability of faces lo..hi-1.

    Parameters
    ----------
    lo, hi : int
        The faces to do (faces are independent: run ranges in parallel).
    vertices : (V, 3) float64
    faces : (F, 3) int64
    uvs : (F, 3, 2) float64 or (0, 3, 2)
        Corner UVs to check for finiteness; an empty array skips that check.
    cross : (F, 3) float64, output
        (b - a) x (c - a), twice the area times the unit normal; 0 for faces
        that are not drawable.
    face_n : (F, 3) float64, output
        cross / |cross|; 0 for faces that are not drawable.
    face_ok : (F,) bool, output
        Finite vertices and UVs and a non-zero, finite cross product.
    finite : (F,) bool, output
        Finite vertices and UVs.
    """
    check_uv = uvs.shape[0] > 0
    for f in range(lo, hi):
        a, b, c = faces[f, 0], faces[f, 1], faces[f, 2]
        # finite corners and UVs: x * 0 is 0 for a finite x, NaN otherwise (no branch per value)
        zero = 0.0
        if check_uv:
            for k in range(3):
                zero += uvs[f, k, 0] * 0.0 + uvs[f, k, 1] * 0.0
        for d in range(3):
            zero += vertices[a, d] * 0.0 + vertices[b, d] * 0.0 + vertices[c, d] * 0.0
        ok = zero == 0.0
        finite[f] = ok
        nx = ny = nz = 0.0
        length = 0.0
        if ok:
            e1x = vertices[b, 0] - vertices[a, 0]
            e1y = vertices[b, 1] - vertices[a, 1]
            e1z = vertices[b, 2] - vertices[a, 2]
            e2x = vertices[c, 0] - vertices[a, 0]
            e2y = vertices[c, 1] - vertices[a, 1]
            e2z = vertices[c, 2] - vertices[a, 2]
            # cross(e1, e2): its length is twice the face area
            nx = e1y * e2z - e1z * e2y
            ny = e1z * e2x - e1x * e2z
            nz = e1x * e2y - e1y * e2x
            length = np.sqrt(nx * nx + ny * ny + nz * nz)
            ok = length > 0.0 and length < np.inf
        face_ok[f] = ok
        if ok:
            cross[f, 0], cross[f, 1], cross[f, 2] = nx, ny, nz
            face_n[f, 0], face_n[f, 1], face_n[f, 2] = nx / length, ny / length, nz / length
        else:
            cross[f, 0] = cross[f, 1] = cross[f, 2] = 0.0
            face_n[f, 0] = face_n[f, 1] = face_n[f, 2] = 0.0


@ngjit
def plain_normals_kernel(faces, group, cross, face_ok, acc, length, out):
    """Area-weighted vertex normals over welded positions (SPEC section 9).

    Parameters
    ----------
    faces : (F, 3) int64
    group : (V,) int64
    cross : (F, 3) float64
    face_ok : (F,) bool
    acc : (G, 3) float64, output, zeroed by the caller
        The sum of ``cross`` over the drawable faces with a corner at each
        position, in face order.
    length : (G,) float64, output
        The length of each sum.
    out : (V, 3) float64, output
        ``acc[group[i]]`` normalised; 0 where that sum is 0.
    """
    for f in range(faces.shape[0]):
        if face_ok[f]:
            for k in range(3):
                g = group[faces[f, k]]
                acc[g, 0] += cross[f, 0]
                acc[g, 1] += cross[f, 1]
                acc[g, 2] += cross[f, 2]
    for g in range(acc.shape[0]):
        length[g] = np.sqrt(acc[g, 0] * acc[g, 0] + acc[g, 1] * acc[g, 1] + acc[g, 2] * acc[g, 2])
    for i in range(out.shape[0]):
        g = group[i]
        if length[g] > 0.0:
            out[i, 0], out[i, 1], out[i, 2] = acc[g, 0] / length[g], acc[g, 1] / length[g], acc[g, 2] / length[g]
        else:
            out[i, 0] = out[i, 1] = out[i, 2] = 0.0


@ngjit
def corner_lists_kernel(faces, group, face_ok, flag, start, items, corner):
    """The corners of drawable faces at each flagged welded position, in face order (a counting sort).

    Parameters
    ----------
    faces : (F, 3) int64
    group : (V,) int64
    face_ok : (F,) bool
    flag : (G,) bool
        The positions to list (the others get no corners).
    start : (G + 1,) int64, output
        Corners of group g are ``items[start[g]:start[g + 1]]``.
    items : (3 F,) int64, output
        The face f of each corner; only the first ``start[G]`` are written.
    corner : (3 F,) int64, output
        The corner id ``3 f + k`` of each.
    """
    start[:] = 0
    for f in range(faces.shape[0]):
        if face_ok[f]:
            for k in range(3):
                g = group[faces[f, k]]
                if flag[g]:
                    start[g + 1] += 1
    for g in range(start.shape[0] - 1):
        start[g + 1] += start[g]
    fill = start[:-1].copy()
    for f in range(faces.shape[0]):
        if face_ok[f]:
            for k in range(3):
                g = group[faces[f, k]]
                if not flag[g]:
                    continue
                items[fill[g]] = f
                corner[fill[g]] = 3 * f + k
                fill[g] += 1


@leafjit
def _unit(x, y, z):
    """(x, y, z) / |(x, y, z)|, or 0 when it is 0."""
    length = np.sqrt(x * x + y * y + z * z)
    if length > 0.0:
        return x / length, y / length, z / length
    return 0.0, 0.0, 0.0


@ngjit
def crease_range(g0, g1, start, items, corner, cross, face_n, cos_limit, base, normals, index):
    """Corner normals with a crease angle, for the welded positions g0..g1-1 (SPEC section 12).

    The normal at corner (f, k) is the normalised sum of ``cross`` (area-weighted
    normals) over the faces f' at the same position whose unit normal is within
    the crease angle of f's own (``face_n[f] . face_n[f'] > cos_limit``), f
    itself always included, summed in face order. Corners of one position
    with bit-identical normals share one row of ``normals``.

    Parameters
    ----------
    g0, g1 : int
        The positions to do (independent: run ranges in parallel).
    start, items, corner : from ``corner_lists_kernel``
    cross, face_n : (F, 3) float64
    cos_limit : float
    base : int
        Rows are written from ``base`` on.
    normals : (base + N, 3) float64, output
        Row ``base + start[g] + j`` holds the j-th corner normal of position g.
    index : (3 F,) int64, output
        The row of ``normals`` of corner ``3 f + k`` (listed corners only).
    """
    for g in range(g0, g1):
        s, e = start[g], start[g + 1]
        # the usual case: every pair of faces here within the angle, one normal for all corners
        smooth = True
        for a in range(s, e):
            fa = items[a]
            for b in range(a + 1, e):
                fb = items[b]
                if not (face_n[fa, 0] * face_n[fb, 0] + face_n[fa, 1] * face_n[fb, 1]
                        + face_n[fa, 2] * face_n[fb, 2]) > cos_limit:
                    smooth = False
                    break
            if not smooth:
                break
        if smooth:
            sx = sy = sz = 0.0
            for a in range(s, e):
                fa = items[a]
                sx += cross[fa, 0]
                sy += cross[fa, 1]
                sz += cross[fa, 2]
            sx, sy, sz = _unit(sx, sy, sz)
            if e > s:
                normals[base + s, 0], normals[base + s, 1], normals[base + s, 2] = sx, sy, sz
            for a in range(s, e):
                index[corner[a]] = base + s
            continue
        for a in range(s, e):
            fa = items[a]
            sx = sy = sz = 0.0
            for b in range(s, e):
                fb = items[b]
                if fb == fa or (face_n[fa, 0] * face_n[fb, 0] + face_n[fa, 1] * face_n[fb, 1]
                                + face_n[fa, 2] * face_n[fb, 2]) > cos_limit:
                    sx += cross[fb, 0]
                    sy += cross[fb, 1]
                    sz += cross[fb, 2]
            sx, sy, sz = _unit(sx, sy, sz)
            row = base + a
            for b in range(s, a):  # an earlier corner of this position with the same normal
                r = index[corner[b]]
                if (r == base + b and normals[r, 0] == sx and normals[r, 1] == sy and normals[r, 2] == sz):
                    row = r
                    break
            normals[base + a, 0], normals[base + a, 1], normals[base + a, 2] = sx, sy, sz
            index[corner[a]] = row


@ngjit
def compact_rows_kernel(index, base, normals, out):
    """Pack the rows from ``base`` on of ``normals`` that ``index`` uses, in order of first use, into ``out``.

    Parameters
    ----------
    index : (C,) int64, input and output
        Row of every corner; rows from ``base`` on are renumbered (to ``base + j``).
    base : int
        Rows below it stay where they are.
    normals : (R, 3) float64
    out : (R - base, 3) float64, output
        Row j holds the row that is now ``base + j``.

    Returns
    -------
    int
        The number of rows in use after packing.
    """
    new = empty(normals.shape[0], np.int64)
    new[:] = -1
    n = base
    for c in range(index.shape[0]):
        r = index[c]
        if r < base:
            continue
        if new[r] < 0:
            new[r] = n
            out[n - base, 0], out[n - base, 1], out[n - base, 2] = normals[r, 0], normals[r, 1], normals[r, 2]
            n += 1
        index[c] = new[r]
    return n


@ngjit
def flag_creases_range(lo, hi, faces, group, face_n, face_ok, acc, length, cos_half, flag):
    """Flag the welded positions where a face of lo..hi-1 is not within half the crease angle of the mean.

    A position none of whose faces is flagged has every pair of its faces
    within the crease angle (angle(f, m) + angle(m, f') bounds angle(f, f')),
    so its corner normals are the plain sum ``acc``: only flagged positions
    need the pairwise test. ``acc`` and ``length`` are from ``plain_normals_kernel``.
    ``flag`` is written True only (races are benign).
    """
    for f in range(lo, hi):
        if not face_ok[f]:
            continue
        for k in range(3):
            g = group[faces[f, k]]
            if flag[g]:
                continue
            if not (face_n[f, 0] * acc[g, 0] + face_n[f, 1] * acc[g, 1] + face_n[f, 2] * acc[g, 2]
                    > (cos_half + 1e-12) * length[g]):
                flag[g] = True


@ngjit
def face_geometry(vertices, faces, corners, cross, area, non_finite, zero_area):
    """Corners, doubled-area vectors, areas and the skip masks of every face (see ``geometry.face_geometry``).

    Parameters
    ----------
    vertices : (V, 3) float64
    faces : (F, 3) int64
    corners : (F, 3, 3) float64
        Output: ``vertices[faces]``.
    cross : (F, 3) float64
        Output: (b - a) x (c - a), 0 for a face with a non-finite corner.
    area : (F,) float64
        Output: half the length of ``cross``.
    non_finite, zero_area : (F,) bool
        Output: a corner is NaN or infinite; the face has no area (its cross
        product is below 1e-12 of its longest edge squared, or exactly zero).

    Notes
    -----
    The sums are numpy's (``linalg.norm``: (x^2 + y^2) + z^2; ``einsum`` of
    an edge with itself: (x^2 + z^2) + y^2), so the results are the same bits.
    """
    for f in range(faces.shape[0]):
        finite = True
        for i in range(3):
            for k in range(3):
                x = vertices[faces[f, i], k]
                corners[f, i, k] = x
                finite = finite and np.isfinite(x)
        non_finite[f] = not finite
        ax, ay, az = corners[f, 1, 0] - corners[f, 0, 0], corners[f, 1, 1] - corners[f, 0, 1], \
            corners[f, 1, 2] - corners[f, 0, 2]
        bx, by, bz = corners[f, 2, 0] - corners[f, 0, 0], corners[f, 2, 1] - corners[f, 0, 1], \
            corners[f, 2, 2] - corners[f, 0, 2]
        if finite:
            cross[f, 0] = ay * bz - az * by
            cross[f, 1] = az * bx - ax * bz
            cross[f, 2] = ax * by - ay * bx
        else:
            cross[f, 0] = cross[f, 1] = cross[f, 2] = 0.0
        twice = np.sqrt((cross[f, 0] * cross[f, 0] + cross[f, 1] * cross[f, 1]) + cross[f, 2] * cross[f, 2])
        area[f] = 0.5 * twice
        longest2 = 0.0
        if finite:
            longest2 = -np.inf
            for i in range(3):  # edge i: corner i minus corner i - 1
                ex = corners[f, i, 0] - corners[f, (i + 2) % 3, 0]
                ey = corners[f, i, 1] - corners[f, (i + 2) % 3, 1]
                ez = corners[f, i, 2] - corners[f, (i + 2) % 3, 2]
                longest2 = most(longest2, (ex * ex + ez * ez) + ey * ey)
        zero_area[f] = finite and (twice == 0.0 or twice <= 1e-12 * longest2)
