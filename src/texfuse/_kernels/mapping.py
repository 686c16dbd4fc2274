"""Kernels of stage 6: greedy segment -> chart matching, tile packing, atlas filling."""

import numba
import numpy as np

from . import ngjit, parjit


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


@parjit
def fill_atlas(fused, labels, window, dest, segment, outside, use_outside, pad, atlas):
    """Copy every tile's texels from the fused texture into the atlas, padding included.

    Parameters
    ----------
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
        Texels of padding around each tile; the tile's edge texels are
        repeated into it.
    atlas : (Ha, Wa, 3) uint8
        Output.
    """
    h_img, w_img = labels.shape
    for t in numba.prange(window.shape[0]):
        r0, c0, h, w = window[t, 0], window[t, 1], window[t, 2], window[t, 3]
        for i in range(-pad, h + pad):
            ti = min(max(i, 0), h - 1)
            sr = r0 + ti
            inside_r = 0 <= sr < h_img
            sr = min(max(sr, 0), h_img - 1)
            ar = dest[t, 0] + i
            for j in range(-pad, w + pad):
                tj = min(max(j, 0), w - 1)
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
