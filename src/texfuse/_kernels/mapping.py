"""Kernels of stage 6: segment moments, exact and greedy segment -> chart matching, box projection, cover
islands and cells, tile packing, atlas filling and UVs, and seam blending."""

import numpy as np

from . import empty, leafjit, least, most, ngjit


@leafjit
def _find_root(link, i):
    """Follow ``link`` from ``i`` to a fixed point, compressing the path on the way back."""
    root = i
    while link[root] != root:
        root = link[root]
    while link[i] != root:
        nxt = link[i]
        link[i] = root
        i = nxt
    return root


@ngjit
def greedy_match(chart_log_area, segment_log_area, segment_order, log_tol, match):
    """Match each segment to the free chart nearest in log area, within ``log_tol``.

    Parameters
    ----------
    chart_log_area : (C,) float64
        ln of the chart areas, sorted ascending.
    segment_log_area : (S,) float64
        ln of the segments' world areas.
    segment_order : (S,) int64
        Order in which segments choose (the caller passes largest first).
    log_tol : float
        ln(tol): a pair is compatible when |ln ratio| <= log_tol.
    match : (S,) int64
        Output, filled with -1 by the caller: the position in the sorted
        chart order matched to each segment, -1 when none.

    Notes
    -----
    Free positions are found with two union-find "next free" arrays, one
    looking right and one looking left, so the whole run is
    O((S + C) log C): a binary search per segment and near-constant work
    to skip taken charts.
    """
    n = chart_log_area.shape[0]
    right = empty(n + 1, np.int64)  # root of p: first free position >= p (n: none)
    left = empty(n + 1, np.int64)   # root of p, minus 1: last free position <= p - 1 (-1: none)
    for p in range(n + 1):
        right[p] = left[p] = p
    for t in range(segment_order.shape[0]):
        s = segment_order[t]
        x = segment_log_area[s]
        p = np.searchsorted(chart_log_area, x)
        r = _find_root(right, p)
        l = _find_root(left, p) - 1
        best = -1
        best_d = log_tol
        if r < n and chart_log_area[r] - x <= best_d:
            best, best_d = r, chart_log_area[r] - x
        if l >= 0 and x - chart_log_area[l] <= best_d and (best < 0 or x - chart_log_area[l] < best_d):
            best, best_d = l, x - chart_log_area[l]
        if best >= 0:
            match[s] = best
            right[best] = best + 1
            left[best + 1] = best
    return match


@ngjit
def min_cost_assignment(cost, col_of_row):
    """The assignment of every row of a wide ``cost`` (n_r <= n_c) to its own column, at the least total cost.

    Parameters
    ----------
    cost : (n_r, n_c) float64, finite (negative costs too: the first step
        from each row takes its cheapest column, whatever its sign)
    col_of_row : (n_r,) int64, output
        The column given to each row.

    Returns
    -------
    bool
        False when no finite assignment exists.

    Notes
    -----
    The shortest augmenting path method (Jonker-Volgenant, in the form of
    Crouse 2016, pp. 1685-1686): rows join one at a time; from each, a
    Dijkstra search over reduced costs ``cost - u - v`` finds the cheapest
    path to a free column, along which the assignment flips, and the duals
    ``u``, ``v`` are updated. The choices where paths cost the same are
    those of ``scipy.optimize.linear_sum_assignment`` (the columns scanned
    from the last, a free column preferred on a tie), so the two give the
    same assignment (tested), ties included.
    """
    n_r, n_c = cost.shape
    u = empty(n_r, np.float64)
    u[:] = 0.0
    v = empty(n_c, np.float64)
    v[:] = 0.0
    dist = empty(n_c, np.float64)  # cost of the shortest path found so far to each column
    came_from = empty(n_c, np.int64)  # the row before each column on that path
    came_from[:] = -1
    row_of_col = empty(n_c, np.int64)
    row_of_col[:] = -1
    col_of_row[:] = -1
    row_seen = empty(n_r, np.bool_)
    row_seen[:] = False
    col_done = empty(n_c, np.bool_)
    col_done[:] = False
    todo = empty(n_c, np.int64)  # columns not yet reached, in scan order
    for start in range(n_r):
        for t in range(n_c):
            todo[t] = n_c - 1 - t
        n_todo = n_c
        row_seen[:] = False
        col_done[:] = False
        dist[:] = np.inf
        reached = 0.0
        i = start
        free = -1
        while free < 0:
            row_seen[i] = True
            pick = -1
            lowest = np.inf
            for t in range(n_todo):
                j = todo[t]
                d = reached + cost[i, j] - u[i] - v[j]
                if d < dist[j]:
                    came_from[j] = i
                    dist[j] = d
                if dist[j] < lowest or (dist[j] == lowest and row_of_col[j] < 0):
                    lowest = dist[j]
                    pick = t
            if lowest == np.inf:
                return False
            reached = lowest
            j = todo[pick]
            col_done[j] = True
            n_todo -= 1
            todo[pick] = todo[n_todo]
            if row_of_col[j] < 0:
                free = j
            else:
                i = row_of_col[j]
        u[start] += reached
        for r in range(n_r):
            if row_seen[r] and r != start:
                u[r] += reached - dist[col_of_row[r]]
        for c in range(n_c):
            if col_done[c]:
                v[c] -= reached - dist[c]
        j = free  # flip the path: each row on it takes the column after it
        while True:
            i = came_from[j]
            row_of_col[j] = i
            j, col_of_row[i] = col_of_row[i], j
            if i == start:
                break
    return True


@ngjit
def shelf_pack(heights, widths, atlas_width, dest):
    """Place padded tiles on shelves, left to right, in the given order; return the atlas height.

    Parameters
    ----------
    heights, widths : (T,) int64
        Padded tile sizes, each width <= ``atlas_width``.
    atlas_width : int
    dest : (T, 2) int64
        Output: row and column of each padded tile's top-left texel.
    """
    x = 0
    y = 0
    shelf = 0
    for t in range(heights.shape[0]):
        if x + widths[t] > atlas_width:
            y += shelf
            x = 0
            shelf = 0
        dest[t, 0] = y
        dest[t, 1] = x
        x += widths[t]
        if heights[t] > shelf:
            shelf = heights[t]
    return y + shelf


@ngjit
def fill_atlas(lo, hi, fused, labels, window, dest, segment, outside, use_outside, pad, pad_from_texture, atlas):
    """Copy the texels of tiles ``lo..hi-1`` from the fused texture into the atlas, padding included.

    Parameters
    ----------
    lo, hi : int
        The range of tiles.
    fused : (H, W, 3) uint8
    labels : (H, W) int32
    window : (T, 4) int64
        Each tile's source window in the fused texture: row, column (of its
        top-left texel, may be outside the image), height, width.
    dest : (T, 2) int64
        Atlas row and column of the tile's top-left texel (padding excluded).
    segment : (T,) int64
        The segment a tile shows, -1 for the background tile.
    outside : (3,) uint8
        Colour of texels outside the segment when ``use_outside``.
    use_outside : bool
    pad : int
        Texels of padding around each tile.
    pad_from_texture : bool
        True: the padding continues the fused texture around the window;
        False: it repeats the tile's edge texels. Either way clamped at the
        image border.
    atlas : (Ha, Wa, 3) uint8
        Output.
    """
    h_img, w_img = labels.shape
    atlas_flat, fused_flat = atlas.reshape(-1), fused.reshape(-1)
    for t in range(lo, hi):
        r0, c0, h, w = window[t, 0], window[t, 1], window[t, 2], window[t, 3]
        if h == 0 or w == 0:  # an empty tile (tile 0 when no face uses it)
            continue
        masked = use_outside and segment[t] >= 0
        # the columns whose texel is the image's texel of the same column (no clamping): a plain copy
        j_lo = most(-pad if pad_from_texture else 0, -c0)
        j_hi = least(w + pad if pad_from_texture else w, w_img - c0)
        plain = not masked and j_lo < j_hi
        skip = j_hi - j_lo if plain else 0  # columns copied plainly, left out of the texel loop
        for i in range(-pad, h + pad):
            ti = i if pad_from_texture else least(most(i, 0), h - 1)
            sr = r0 + ti
            inside_r = 0 <= sr < h_img
            sr = least(most(sr, 0), h_img - 1)
            ar = dest[t, 0] + i
            if plain:
                # unsigned flat indices: no wraparound checks, so the copy runs at memory speed
                a0 = np.uint64(3 * (ar * atlas.shape[1] + dest[t, 1] + j_lo))
                f0 = np.uint64(3 * (sr * w_img + c0 + j_lo))
                for k in range(np.uint64(3 * skip)):
                    atlas_flat[a0 + k] = fused_flat[f0 + k]
            for jj in range(-pad, w + pad - skip):
                j = jj + skip if jj >= j_lo else jj
                tj = j if pad_from_texture else least(most(j, 0), w - 1)
                sc = c0 + tj
                inside = inside_r and 0 <= sc < w_img
                sc = least(most(sc, 0), w_img - 1)
                ac = dest[t, 1] + j
                if masked and (not inside or labels[sr, sc] != segment[t]):
                    for k in range(3):
                        atlas[ar, ac, k] = outside[k]
                else:
                    for k in range(3):
                        atlas[ar, ac, k] = fused[sr, sc, k]


@leafjit
def _bilinear(image, x, y, out):
    """``out (3,)``: ``image (H, W, 3)`` sampled bilinearly at image point (x right, y down; texel
    centres at +0.5), clamped at the border."""
    h, w = image.shape[0], image.shape[1]
    u = least(most(x - 0.5, 0.0), w - 1.0)
    v = least(most(y - 0.5, 0.0), h - 1.0)
    j0 = least(np.int64(u), w - 1)
    i0 = least(np.int64(v), h - 1)
    j1 = least(j0 + 1, w - 1)
    i1 = least(i0 + 1, h - 1)
    fu = u - j0
    fv = v - i0
    for k in range(3):
        top = image[i0, j0, k] * (1.0 - fu) + image[i0, j1, k] * fu
        bottom = image[i1, j0, k] * (1.0 - fu) + image[i1, j1, k] * fu
        out[k] = top * (1.0 - fv) + bottom * fv


@leafjit
def _row_span(x0, y0, x1, y1, band, y):
    """The x interval where the horizontal line at ``y`` meets the capsule of radius ``band`` about the
    segment (x0, y0)-(x1, y1) (empty when lo > hi). The capsule is convex, so the span is one interval:
    the hull of the line's spans in the two end disks and in the band along the segment."""
    lo, hi = np.inf, -np.inf
    for cx, cy in ((x0, y0), (x1, y1)):
        dy = y - cy
        if dy * dy <= band * band:
            r = np.sqrt(band * band - dy * dy)
            lo, hi = least(lo, cx - r), most(hi, cx + r)
    dx, dy = x1 - x0, y1 - y0
    length = np.sqrt(dx * dx + dy * dy)
    # along: 0 <= ((x - x0) dx + (y - y0) dy) / length^2 <= 1; across: |dx (y - y0) - dy (x - x0)| <= band length
    s_lo, s_hi = -np.inf, np.inf
    if dx != 0.0:
        a = x0 - (y - y0) * dy / dx
        b = x0 + (length * length - (y - y0) * dy) / dx
        s_lo, s_hi = most(s_lo, least(a, b)), least(s_hi, most(a, b))
    elif not (0.0 <= (y - y0) * dy <= length * length):
        return lo, hi
    if dy != 0.0:
        a = x0 + (dx * (y - y0) - band * length) / dy
        b = x0 + (dx * (y - y0) + band * length) / dy
        s_lo, s_hi = most(s_lo, least(a, b)), least(s_hi, most(a, b))
    elif abs(dx * (y - y0)) > band * length:
        return lo, hi
    if s_lo <= s_hi:
        lo, hi = least(lo, s_lo), most(hi, s_hi)
    return lo, hi


@ngjit
def blend_seams(lo, hi, edge_ptr, edges, affine, window, dest, pad, band, fused, atlas):
    """Blend the texels of tiles ``lo..hi-1`` near their chart's border edges with the neighbours' texture.

    A texel at signed distance ``d`` from its nearest border edge (positive
    into the tile's chart, in texels) takes the weight
    ``w = clip(0.5 (1 - d / band), 0, 1)`` of the fused texture where the
    neighbouring chart's mapping, extended across the edge, puts it:
    ``(1 - w) texel + w fused(affine (x, y, 1))``. The neighbour's tile does
    the same from its side, so both show half and half at the edge. Texels
    up to 1.5 beyond an edge (read by bilinear sampling at it) take part too.

    Parameters
    ----------
    lo, hi : int
        The range of tiles.
    edge_ptr : (T + 1,) int64
        CSR pointers: the border edges of tile t are ``edge_ptr[t]..edge_ptr[t + 1]-1``.
    edges : (E, 6) float64
        Each edge's ends (x0, y0, x1, y1) and a point inside its face (x2,
        y2), in image coordinates of the tile's window (x right, y down).
    affine : (E, 2, 3) float64
        Image point of the tile -> image point of the fused texture where
        the neighbour's mapping puts it.
    window, dest : (T, 4), (T, 2) int64
        As in :func:`fill_atlas`.
    pad : int
    band : float
        Texels.
    fused : (H, W, 3) uint8
    atlas : (Ha, Wa, 3) uint8
        Input and output.

    Notes
    -----
    Two passes per tile over the texels within the band of its edges: the
    first finds every texel's nearest edge, the second blends the texels it
    found (each once). The scratch space, as large as the largest tile's
    edge area of the range, is made once per call: ``which`` holds an edge
    index, valid only within the current tile's ``e0..e1-1``, so it needs
    no clearing between tiles.
    """
    # the texel area of each tile's edges (the union of their bounding boxes, band included); the largest
    size = 0
    for t in range(lo, hi):
        u_lo, u_hi, v_lo, v_hi = _edge_area(edges, edge_ptr[t], edge_ptr[t + 1], window[t], pad, band)
        if u_hi > u_lo and v_hi > v_lo:
            size = most(size, (u_hi - u_lo) * (v_hi - v_lo))
    # per texel: the squared distance to the nearest edge (negative outside) and that edge; the texels
    # with an edge, in the order found (int32: an atlas has fewer than 2^31 texels and edges)
    signed = empty(size, np.float32)
    which = empty(size, np.int32)
    which[:] = -1
    touched = empty(size, np.int32)
    sample = empty(3, np.float64)
    band2 = band * band
    for t in range(lo, hi):
        e0, e1 = edge_ptr[t], edge_ptr[t + 1]
        u_lo, u_hi, v_lo, v_hi = _edge_area(edges, e0, e1, window[t], pad, band)
        if u_hi <= u_lo or v_hi <= v_lo:
            continue
        r0, c0 = window[t, 0] - pad, window[t, 1] - pad     # image point of the padded tile's texel (0, 0)
        th = window[t, 2] + 2 * pad
        width = v_hi - v_lo
        count = 0
        # pass 1: every texel's nearest edge and its signed squared distance (positive into the chart)
        for e in range(e0, e1):
            x0, y0, x1, y1, x2, y2 = edges[e, 0], edges[e, 1], edges[e, 2], edges[e, 3], edges[e, 4], edges[e, 5]
            dx, dy = x1 - x0, y1 - y0
            length2 = dx * dx + dy * dy
            if length2 <= 0.0:
                continue
            side = 1.0 if dx * (y2 - y0) - dy * (x2 - x0) >= 0.0 else -1.0
            i_lo = most(np.int64(np.floor(least(y0, y1) - band - r0)), 0)
            i_hi = least(np.int64(np.ceil(most(y0, y1) + band - r0)) + 1, th)
            for i in range(i_lo, i_hi):
                y = r0 + i + 0.5
                j_lo, j_hi = _edge_columns(x0, y0, x1, y1, side, band, y, c0, v_lo, v_hi)
                for j in range(j_lo, j_hi):
                    x = c0 + j + 0.5
                    along = least(most(((x - x0) * dx + (y - y0) * dy) / length2, 0.0), 1.0)
                    px, py = x - (x0 + along * dx), y - (y0 + along * dy)
                    d2 = px * px + py * py
                    if d2 >= band2:
                        continue
                    n = (i - u_lo) * width + j - v_lo
                    k = which[n]
                    seen = e0 <= k < e1
                    if seen and d2 >= abs(signed[n]):
                        continue
                    inward = side * (dx * (y - y0) - dy * (x - x0)) >= 0.0
                    if not inward and d2 > 2.25:
                        continue
                    signed[n] = d2 if inward else -d2
                    which[n] = e
                    if not seen:
                        touched[count] = n
                        count += 1
        # pass 2: blend every texel found with the texture across its nearest edge
        for m in range(count):
            n = touched[m]
            e = which[n]
            i, j = u_lo + n // width, v_lo + n % width
            x, y = c0 + j + 0.5, r0 + i + 0.5
            d = np.sqrt(abs(signed[n]))
            d = d if signed[n] >= 0 else -d
            weight = least(most(0.5 * (1.0 - d / band), 0.0), 1.0)
            sx = affine[e, 0, 0] * x + affine[e, 0, 1] * y + affine[e, 0, 2]
            sy = affine[e, 1, 0] * x + affine[e, 1, 1] * y + affine[e, 1, 2]
            _bilinear(fused, sx, sy, sample)
            ar, ac = dest[t, 0] - pad + i, dest[t, 1] - pad + j
            for c in range(3):
                value = (1.0 - weight) * atlas[ar, ac, c] + weight * sample[c]
                atlas[ar, ac, c] = least(most(np.int64(value + 0.5), 0), 255)


@leafjit
def _edge_area(edges, e0, e1, window, pad, band):
    """Rows ``u_lo..u_hi-1`` and columns ``v_lo..v_hi-1`` of a padded tile (``window``: row, column,
    height, width) within ``band`` of the bounding box of some edge ``e0..e1-1``."""
    r0, c0 = window[0] - pad, window[1] - pad
    th, tw = window[2] + 2 * pad, window[3] + 2 * pad
    u_lo, u_hi, v_lo, v_hi = th, 0, tw, 0
    for e in range(e0, e1):
        y0, y1 = edges[e, 1], edges[e, 3]
        u_lo = least(u_lo, most(np.int64(np.floor(least(y0, y1) - band - r0)), 0))
        u_hi = most(u_hi, least(np.int64(np.ceil(most(y0, y1) + band - r0)) + 1, th))
        v_lo = least(v_lo, most(np.int64(np.floor(least(edges[e, 0], edges[e, 2]) - band - c0)), 0))
        v_hi = most(v_hi, least(np.int64(np.ceil(most(edges[e, 0], edges[e, 2]) + band - c0)) + 1, tw))
    return u_lo, u_hi, v_lo, v_hi


@leafjit
def _edge_columns(x0, y0, x1, y1, side, band, y, c0, v_lo, v_hi):
    """Columns ``j_lo..j_hi-1`` of the texels on row ``y`` within ``band`` of the edge (x0, y0)-(x1, y1)
    and at most 1.5 texels outside its face (on the ``side`` of it), clipped to ``v_lo..v_hi-1``;
    ``c0`` is the image x of column 0's left side."""
    x_lo, x_hi = _row_span(x0, y0, x1, y1, band, y)
    dx, dy = x1 - x0, y1 - y0
    # side (dx (y - y0) - dy (x - x0)) >= -1.5 length
    slope = side * dy
    reach = 1.5 * np.sqrt(dx * dx + dy * dy) + side * dx * (y - y0)
    if slope > 0.0:
        x_hi = least(x_hi, x0 + reach / slope)
    elif slope < 0.0:
        x_lo = most(x_lo, x0 + reach / slope)
    elif reach < 0.0:
        return 0, 0
    if x_lo > x_hi:  # (so never an infinity to int)
        return 0, 0
    return most(np.int64(np.ceil(x_lo - c0 - 0.5)), v_lo), least(np.int64(np.floor(x_hi - c0 - 0.5)) + 1, v_hi)


@ngjit
def group_bounds(group, values, lo, hi):
    """Per-group bounds: ``lo[g, k]`` and ``hi[g, k]``, the min and max of ``values[n, :, k]`` over the rows n of g.

    Parameters
    ----------
    group : (N,) int64
    values : (N, m, k) float64
        For example the m = 3 corners of N faces, k = 2 coordinates each.
    lo, hi : (G, k) float64
        Output, filled with +inf and -inf by the caller.
    """
    for n in range(group.shape[0]):
        g = group[n]
        for c in range(values.shape[1]):
            for k in range(values.shape[2]):
                lo[g, k] = least(lo[g, k], values[n, c, k])  # (the same as `if v < lo: lo = v`, NaN too)
                hi[g, k] = most(hi[g, k], values[n, c, k])


@ngjit
def segment_moments(labels, area, sums, bbox):
    """One pass over the pixels: area, raw moments and bounding box of every region.

    Parameters
    ----------
    labels : (H, W) int32
        Region labels 0..R-1.
    area : (R,) int64
        Output, zeros from the caller: pixel counts.
    sums : (R, 5) float64
        Output, zeros from the caller: sums of column, row, column^2, row^2
        and column x row (pixel indices).
    bbox : (R, 4) int64
        Output, filled by the caller with (H, W, 0, 0): row0, col0, row1,
        col1 (end exclusive).

    Notes
    -----
    Each run of one label along a row is added at once, from the closed
    forms of the sums over its columns; every sum is an integer below
    2^53, so the float64 sums are exact and the same in any order.
    """
    h, w = labels.shape
    for i in range(h):
        j0 = 0
        while j0 < w:
            r = labels[i, j0]
            j1 = j0 + 1
            while j1 < w and labels[i, j1] == r:
                j1 += 1
            n = j1 - j0  # columns j0..j1-1
            s1 = (j0 + j1 - 1) * n // 2
            s2 = ((j1 - 1) * j1 * (2 * j1 - 1) - (j0 - 1) * j0 * (2 * j0 - 1)) // 6
            area[r] += n
            sums[r, 0] += s1
            sums[r, 1] += i * n
            sums[r, 2] += s2
            sums[r, 3] += i * i * n
            sums[r, 4] += i * s1
            if i < bbox[r, 0]:
                bbox[r, 0] = i
            if j0 < bbox[r, 1]:
                bbox[r, 1] = j0
            if i + 1 > bbox[r, 2]:
                bbox[r, 2] = i + 1
            if j1 > bbox[r, 3]:
                bbox[r, 3] = j1
            j0 = j1


@ngjit
def point_bounds(points, lo, hi):
    """``lo[k]``, ``hi[k]``: the min and max of ``points[..., k]`` over all points (N, m, k).

    ``lo`` and ``hi`` are filled with +inf and -inf by the caller.
    """
    for n in range(points.shape[0]):
        for c in range(points.shape[1]):
            for k in range(points.shape[2]):
                v = points[n, c, k]
                if v < lo[k]:
                    lo[k] = v
                if v > hi[k]:
                    hi[k] = v


#: the (u, v) world axes of box projection by ``_box_axis`` (2 main + positive):
#: -x (z, y), +x (y, z), -y (x, z), +y (z, x), -z (y, x), +z (x, y)
BOX_U = (2, 1, 0, 2, 1, 0)
BOX_V = (1, 2, 2, 0, 0, 1)


@ngjit
def box_texels(corners, normal, lo, scale, offset, use_offset, out):
    """Box projection of triangle corners: ``out[n, c] = (corners[n, c, (a, b)] - lo[(a, b)]) * scale``
    (``+ offset`` when ``use_offset``), (a, b) the world axes of the main axis of ``normal[n]``.

    The main axis is the first of the largest ``|normal[n, k]|``; the axes
    pairs are, by main axis and sign: +x (y, z), -x (z, y), +y (z, x),
    -y (x, z), +z (x, y), -z (y, x).

    Parameters
    ----------
    corners : (N, 3, 3) float64
    normal : (N, 3) float64
    lo : (3,) float64
    scale : float
    offset : (2,) float64
    use_offset : bool
    out : (N, 3, 2) float64
        Output.
    """
    for n in range(corners.shape[0]):
        axis = _box_axis(normal, n)
        a, b = BOX_U[axis], BOX_V[axis]
        for c in range(3):
            x = (corners[n, c, a] - lo[a]) * scale
            y = (corners[n, c, b] - lo[b]) * scale
            if use_offset:
                x += offset[0]
                y += offset[1]
            out[n, c, 0] = x
            out[n, c, 1] = y


@ngjit
def move_groups(tex, group, lo, moved_lo, shrink):
    """In place: ``tex[n, c] = moved_lo[g] + (tex[n, c] - lo[g]) * shrink[g]`` with g = ``group[n]``.

    Parameters
    ----------
    tex : (N, 3, 2) float64
    group : (N,) int64
    lo, moved_lo : (G, 2) float64
    shrink : (G,) float64
    """
    for n in range(tex.shape[0]):
        g = group[n]
        for c in range(tex.shape[1]):
            for k in range(2):
                tex[n, c, k] = moved_lo[g, k] + (tex[n, c, k] - lo[g, k]) * shrink[g]


@ngjit
def cover_islands(face_chart, face, other, matched, normal, link, island):
    """Number the islands of unmatched charts in order of their lowest chart (see ``atlas.cover_islands``).

    Two unmatched charts are joined across a border (face ``face[b]`` of one,
    ``other[b]`` of the other) when their normals have the same main axis
    (the first largest ``|normal[c, k]|``) and sign.

    Parameters
    ----------
    face_chart : (F,) int64
    face, other : (B,) int64
        The border edges' faces on either side.
    matched : (C,) bool
    normal : (C, 3) float64
    link : (C,) int64
        Work space (union-find parents), ``arange(C)`` from the caller.
    island : (C,) int64
        Output, -1 from the caller: the island of every unmatched chart.
    """
    for b in range(face.shape[0]):
        p, q = face_chart[face[b]], face_chart[other[b]]
        if matched[p] or matched[q] or _box_axis(normal, p) != _box_axis(normal, q):
            continue
        p, q = _find_root(link, p), _find_root(link, q)
        if p != q:
            link[most(p, q)] = least(p, q)
    count = 0
    for c in range(link.shape[0]):  # a root is its island's lowest chart: roots come first in chart order
        if matched[c]:
            continue
        r = _find_root(link, c)
        if r == c:
            island[c] = count
            count += 1
        else:
            island[c] = island[r]


@leafjit
def _box_axis(normal, c):
    """2 main + (normal[c, main] >= 0), main the first of the largest ``|normal[c, k]|``."""
    main = 0
    best = abs(normal[c, 0])
    for k in range(1, 3):
        if abs(normal[c, k]) > best:
            main, best = k, abs(normal[c, k])
    return 2 * main + (1 if normal[c, main] >= 0 else 0)


@ngjit
def tile_texels(face_tile, x, y, dest, window, tex):
    """Atlas texel coordinates of the faces on tiles 1..: their laid corners moved into their tile.

    Parameters
    ----------
    face_tile : (N,) int64
        Each face's tile, 0 for tile 0 (left as it is in ``tex``).
    x, y : (N1, 3) float64
        Laid corners (image coordinates) of the faces on tiles 1.., in face order.
    dest : (T, 2) int64
    window : (T, 4) int64
    tex : (N, 3, 2) float64
        Output: ``dest + (x, y) - window`` (the tile's atlas corner plus the offset in its window).
    """
    r = 0
    for n in range(face_tile.shape[0]):
        t = face_tile[n]
        if t <= 0:
            continue
        for c in range(3):
            tex[n, c, 0] = dest[t, 1] + x[r, c] - window[t, 1]
            tex[n, c, 1] = dest[t, 0] + y[r, c] - window[t, 0]
        r += 1


@ngjit
def cover_cells(texels, faces, group, h, cell, n_row, n_col, x, y, key):
    """The laid corners of the faces on cover tiles and the (group, cell) key of each one's tile.

    Parameters
    ----------
    texels : (M, 3, 2) float64
        The faces' cover texels (x right, y up), in [0, w] x [0, h].
    faces : (M,) int64
        Their rows in ``x`` and ``y``.
    group : (M,) int64
        Their projection groups.
    h, cell, n_row, n_col : int
        Texture height, cell size (texels) and the numbers of cell rows and columns.
    x, y : (N, 3) float64
        Output at rows ``faces``: image coordinates (x right, y down).
    key : (M,) int64
        Output: ``(group n_row + row) n_col + col`` of the cell holding the face's centroid.
    """
    for m in range(faces.shape[0]):
        n = faces[m]
        for c in range(3):
            x[n, c] = texels[m, c, 0]
            y[n, c] = h - texels[m, c, 1]
        row = np.int64((y[n, 0] + y[n, 1] + y[n, 2]) / (3 * cell))
        col = np.int64((x[n, 0] + x[n, 1] + x[n, 2]) / (3 * cell))
        key[m] = (group[m] * n_row + row) * n_col + col


@ngjit
def lay_onto(ab, s, cos, sin, centroid, x, y):
    """Footprint corners ``ab (N, 3, 2)`` divided by ``s``, rotated by the angle of ``cos``, ``sin (N,)``
    and moved onto ``centroid (N, 2)`` (x right, y down; the rotation with v up): ``x, y (N, 3)``, output."""
    for n in range(ab.shape[0]):
        for c in range(3):
            a, b = ab[n, c, 0] / s, ab[n, c, 1] / s
            x[n, c] = centroid[n, 0] + (a * cos[n] - b * sin[n])
            y[n, c] = centroid[n, 1] - (a * sin[n] + b * cos[n])
