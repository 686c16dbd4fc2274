"""Kernels of stage 6: segment moments, greedy segment -> chart matching, tile packing, atlas
filling and seam blending."""

import numpy as np

from . import ngjit


@ngjit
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
    right = np.arange(n + 1)  # root of p: first free position >= p (n: none)
    left = np.arange(n + 1)   # root of p, minus 1: last free position <= p - 1 (-1: none)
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
    for t in range(lo, hi):
        r0, c0, h, w = window[t, 0], window[t, 1], window[t, 2], window[t, 3]
        for i in range(-pad, h + pad):
            ti = i if pad_from_texture else min(max(i, 0), h - 1)
            sr = r0 + ti
            inside_r = 0 <= sr < h_img
            sr = min(max(sr, 0), h_img - 1)
            ar = dest[t, 0] + i
            for j in range(-pad, w + pad):
                tj = j if pad_from_texture else min(max(j, 0), w - 1)
                sc = c0 + tj
                inside = inside_r and 0 <= sc < w_img
                sc = min(max(sc, 0), w_img - 1)
                ac = dest[t, 1] + j
                if use_outside and segment[t] >= 0 and (not inside or labels[sr, sc] != segment[t]):
                    for k in range(3):
                        atlas[ar, ac, k] = outside[k]
                else:
                    for k in range(3):
                        atlas[ar, ac, k] = fused[sr, sc, k]


@ngjit
def _bilinear(image, x, y, out):
    """``out (3,)``: ``image (H, W, 3)`` sampled bilinearly at image point (x right, y down; texel
    centres at +0.5), clamped at the border."""
    h, w = image.shape[0], image.shape[1]
    u = min(max(x - 0.5, 0.0), w - 1.0)
    v = min(max(y - 0.5, 0.0), h - 1.0)
    j0 = min(int(u), w - 1)
    i0 = min(int(v), h - 1)
    j1 = min(j0 + 1, w - 1)
    i1 = min(i0 + 1, h - 1)
    fu = u - j0
    fv = v - i0
    for k in range(3):
        top = image[i0, j0, k] * (1.0 - fu) + image[i0, j1, k] * fu
        bottom = image[i1, j0, k] * (1.0 - fu) + image[i1, j1, k] * fu
        out[k] = top * (1.0 - fv) + bottom * fv


@ngjit
def blend_seams(lo, hi, edge_ptr, edges, affine, share, window, dest, pad, band, fused, atlas):
    """Blend the texels of tiles ``lo..hi-1`` near their chart's border edges with the neighbours' texture.

    A texel at signed distance ``d`` from its nearest border edge (positive
    into the tile's chart, in texels) takes the weight
    ``w = clip(share (1 - d / band), 0, 1)`` (``d - 0.5`` for ``share`` 1) of the fused texture where the
    neighbouring chart's mapping, extended across the edge, puts it:
    ``(1 - w) texel + w fused(affine (x, y, 1))``. Texels up to 1.5 beyond an
    edge (read by bilinear sampling at it) take part too.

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
    share : (E,) float64
        The weight at the edge: 0.5 when the neighbour blends its side
        too, 1 when it does not.
    window, dest : (T, 4), (T, 2) int64
        As in :func:`fill_atlas`.
    pad : int
    band : float
        Texels.
    fused : (H, W, 3) uint8
    atlas : (Ha, Wa, 3) uint8
        Input and output.
    """
    sample = np.empty(3)
    for t in range(lo, hi):
        e0, e1 = edge_ptr[t], edge_ptr[t + 1]
        if e0 == e1:
            continue
        r0, c0 = window[t, 0] - pad, window[t, 1] - pad
        th, tw = window[t, 2] + 2 * pad, window[t, 3] + 2 * pad
        best = np.full((th, tw), np.inf)
        signed = np.zeros((th, tw))
        which = np.full((th, tw), -1, dtype=np.int64)
        for e in range(e0, e1):
            x0, y0, x1, y1, x2, y2 = edges[e, 0], edges[e, 1], edges[e, 2], edges[e, 3], edges[e, 4], edges[e, 5]
            dx, dy = x1 - x0, y1 - y0
            length2 = dx * dx + dy * dy
            if length2 <= 0.0:
                continue
            side = 1.0 if dx * (y2 - y0) - dy * (x2 - x0) >= 0.0 else -1.0
            i_lo = max(int(np.floor(min(y0, y1) - band - r0)), 0)
            i_hi = min(int(np.ceil(max(y0, y1) + band - r0)) + 1, th)
            j_lo = max(int(np.floor(min(x0, x1) - band - c0)), 0)
            j_hi = min(int(np.ceil(max(x0, x1) + band - c0)) + 1, tw)
            for i in range(i_lo, i_hi):
                y = r0 + i + 0.5
                for j in range(j_lo, j_hi):
                    x = c0 + j + 0.5
                    along = min(max(((x - x0) * dx + (y - y0) * dy) / length2, 0.0), 1.0)
                    px, py = x - (x0 + along * dx), y - (y0 + along * dy)
                    d = np.sqrt(px * px + py * py)
                    if d >= band or d >= best[i, j]:
                        continue
                    inward = side * (dx * (y - y0) - dy * (x - x0)) >= 0.0
                    if not inward and d > 1.5:
                        continue
                    best[i, j] = d
                    signed[i, j] = d if inward else -d
                    which[i, j] = e
        for i in range(th):
            y = r0 + i + 0.5
            for j in range(tw):
                e = which[i, j]
                if e < 0:
                    continue
                x = c0 + j + 0.5
                # one-sided (share 1): full weight up to half a texel inside, where bilinear sampling at
                # the edge still reads; two-sided: half at the edge, from both sides alike
                offset = 0.5 if share[e] >= 1.0 else 0.0
                weight = min(max(share[e] * (1.0 - (signed[i, j] - offset) / band), 0.0), 1.0)
                sx = affine[e, 0, 0] * x + affine[e, 0, 1] * y + affine[e, 0, 2]
                sy = affine[e, 1, 0] * x + affine[e, 1, 1] * y + affine[e, 1, 2]
                _bilinear(fused, sx, sy, sample)
                ar, ac = dest[t, 0] - pad + i, dest[t, 1] - pad + j
                for k in range(3):
                    value = (1.0 - weight) * atlas[ar, ac, k] + weight * sample[k]
                    atlas[ar, ac, k] = min(max(int(value + 0.5), 0), 255)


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
    """
    h, w = labels.shape
    for i in range(h):
        for j in range(w):
            r = labels[i, j]
            area[r] += 1
            sums[r, 0] += j
            sums[r, 1] += i
            sums[r, 2] += j * j
            sums[r, 3] += i * i
            sums[r, 4] += i * j
            if i < bbox[r, 0]:
                bbox[r, 0] = i
            if j < bbox[r, 1]:
                bbox[r, 1] = j
            if i + 1 > bbox[r, 2]:
                bbox[r, 2] = i + 1
            if j + 1 > bbox[r, 3]:
                bbox[r, 3] = j + 1
