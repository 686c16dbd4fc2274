"""Kernels of stage 1: the sequential variance scan and the colour gather."""

import numpy as np
from numba import prange

from . import ngjit, parjit


@ngjit
def seed_row(gray, sign, i, out_f, out_s):
    """Row i of the seed: the max (min, sign < 0) over k of gray[k, i, :], the lowest such k."""
    K, H, W = gray.shape
    for j in range(W):
        best = gray[0, i, j]
        bk = 0
        for k in range(1, K):
            g = gray[k, i, j]
            better = (g - best) * sign > 0.0  # strictly larger (smaller): ties keep the lowest k
            best = g if better else best
            bk = k if better else bk
        out_f[j] = best
        out_s[j] = bk


@ngjit
def _border_sum(prev, has_prev, cur, nxt, has_next, out_f, j):
    """Sum and count of the in-image neighbours of pixel j of a row, in the order scan_row uses."""
    W = cur.shape[0]
    s = 0.0
    n = 0
    if has_prev:
        for jj in range(max(j - 1, 0), min(j + 2, W)):
            s += prev[jj]
            n += 1
    if j + 1 < W:
        s += cur[j + 1]
        n += 1
    if has_next:
        for jj in range(max(j - 1, 0), min(j + 2, W)):
            s += nxt[jj]
            n += 1
    if j > 0:  # the left neighbour, just chosen, last: the other sums need not wait for it
        s += out_f[j - 1]
        n += 1
    return s, n


@ngjit
def scan_row(gray, sign, i, prev, has_prev, cur, nxt, has_next, out_f, out_s):
    """One row of the scan. prev: the final row i - 1; cur, nxt: the seed of rows i and i + 1.

    Pixel (i, j) takes the G_k(i, j) nearest the mean of its in-image
    8-neighbours' current values: row i - 1 final, the left neighbour just
    chosen (out_f[j - 1]), the right neighbour and row i + 1 still at the
    seed. Minimising |G_k - m| is minimising the variance of the neighbours
    with G_k; the test |n G_k - S| (S the sum, n the count) avoids a division.
    Ties: the seed rule (larger value when sign > 0), then the lowest k,
    without branches (the choice is data-dependent and would be mispredicted).
    ``out_s`` holds the seed's source on entry; a pixel with no neighbour
    (a 1 x 1 image) keeps its seed.
    """
    K = gray.shape[0]
    W = cur.shape[0]
    inner = has_prev and has_next
    for j in range(W):
        if inner and 0 < j < W - 1:  # all 8 neighbours, no bounds to test
            n = 8
            s = (prev[j - 1] + prev[j] + prev[j + 1] + cur[j + 1] + nxt[j - 1] + nxt[j] + nxt[j + 1]) + out_f[j - 1]
        else:
            s, n = _border_sum(prev, has_prev, cur, nxt, has_next, out_f, j)
        if n == 0:
            out_f[j] = cur[j]
            continue
        bk = 0
        bg = gray[0, i, j]
        bd = abs(n * bg - s)
        for k in range(1, K):
            g = gray[k, i, j]
            d = abs(n * g - s)
            better = (d < bd) | ((d == bd) & ((g - bg) * sign > 0.0))
            bd = d if better else bd
            bg = g if better else bg
            bk = k if better else bk
        out_f[j] = bg
        out_s[j] = bk


@ngjit
def scan_rows(gray, use_max, r0, r1, prev0, fused, source, stop_if_same):
    """The scan over rows r0..r1-1 of ``fused`` / ``source`` (H, W); prev0 is row r0 - 1.

    With ``stop_if_same`` the rows already hold a result computed from
    another row r0 - 1 (a guess); the scan stops at the first row that comes
    out the same as before, since every later row then comes out the same
    too (a row depends only on the row above and on the seed). Returns the
    row where it stopped, or r1.
    """
    K, H, W = gray.shape
    sign = 1.0 if use_max else -1.0
    prev = prev0.copy()
    new_f = np.empty(W, dtype=np.float64)
    new_s = np.empty(W, dtype=np.int32)
    cur_f = np.empty(W, dtype=np.float64)
    cur_s = np.empty(W, dtype=np.int32)
    nxt_f = np.empty(W, dtype=np.float64)
    nxt_s = np.empty(W, dtype=np.int32)
    seed_row(gray, sign, r0, cur_f, cur_s)
    for i in range(r0, r1):
        has_next = i + 1 < H
        if has_next:
            seed_row(gray, sign, i + 1, nxt_f, nxt_s)
        new_s[:] = cur_s
        scan_row(gray, sign, i, prev, i > 0, cur_f, nxt_f, has_next, new_f, new_s)
        if stop_if_same:
            same = True
            for j in range(W):
                if new_f[j] != fused[i, j] or new_s[j] != source[i, j]:
                    same = False
                    break
            if same:
                return i
        for j in range(W):
            fused[i, j] = new_f[j]
            source[i, j] = new_s[j]
        prev, new_f = new_f, prev
        cur_f, nxt_f = nxt_f, cur_f
        cur_s, nxt_s = nxt_s, cur_s
    return r1


@parjit
def gather(stack, index, lut, out):
    """out[i, j] = stack[lut[index[i, j]], i, j] for a (K, H, W, C) stack.

    ``lut`` maps index values to inputs: the identity for a source map, the
    region -> input choice for a label map.
    """
    K, H, W, C = stack.shape
    for i in prange(H):
        for j in range(W):
            k = lut[index[i, j]]
            for c in range(C):
                out[i, j, c] = stack[k, i, j, c]


@parjit
def luma(rgb, scale, out):
    """out = (0.299 R + 0.587 G + 0.114 B) / scale (BT.601), in float64, row-parallel."""
    H, W, _ = rgb.shape
    for i in prange(H):
        for j in range(W):
            v = 0.299 * np.float64(rgb[i, j, 0]) + 0.587 * np.float64(rgb[i, j, 1]) + 0.114 * np.float64(rgb[i, j, 2])
            out[i, j] = v / scale if scale != 1.0 else v

