"""Kernels of stage 1: the sequential variance scan and the colour gather."""

import numpy as np
from numba import prange

from . import ngjit, parjit


@ngjit
def seed_row(gray, use_max, i, fused, source):
    """Row i of the seed: the max (min) over k of gray[k, i, j], source the lowest such k."""
    K, H, W = gray.shape
    sign = 1.0 if use_max else -1.0
    for j in range(W):
        best = gray[0, i, j]
        bk = 0
        for k in range(1, K):
            g = gray[k, i, j]
            better = (g - best) * sign > 0.0  # strictly larger (smaller): ties keep the lowest k
            best = g if better else best
            bk = k if better else bk
        fused[i, j] = best
        source[i, j] = bk


@ngjit
def variance_scan(gray, use_max, fused, source):
    """Fill ``fused`` (H, W) float64 and ``source`` (H, W) int32 by the raster scan.

    gray : (K, H, W) float64, the inputs' gray images.
    use_max : True for the ``max`` seed (ties to the larger value), False for ``min``.

    Seed: fused = max (min) over k, source = the lowest such k. Then each pixel p,
    in raster order, takes the G_k(p) nearest to the mean m of its in-image
    8-neighbours' current values; minimising |G_k - m| is the same as
    minimising the variance of the neighbours together with G_k. The test
    ``|n G_k - S|`` (S the neighbours' sum, n their count) avoids a division.
    """
    K, H, W = gray.shape
    sign = 1.0 if use_max else -1.0  # ties: the larger (max) or smaller (min) value
    # seed: pixel-level max (min) fusion, one row ahead of the scan
    seed_row(gray, use_max, 0, fused, source)
    # scan, row by row, left to right
    for i in range(H):
        if i + 1 < H:
            seed_row(gray, use_max, i + 1, fused, source)
        for j in range(W):
            if 0 < i < H - 1 and 0 < j < W - 1:  # interior: all 8 neighbours
                n = 8
                # the left neighbour, just updated, is added last: the sum of the
                # other seven does not wait for the previous pixel
                s = (fused[i - 1, j - 1] + fused[i - 1, j] + fused[i - 1, j + 1] + fused[i, j + 1]
                     + fused[i + 1, j - 1] + fused[i + 1, j] + fused[i + 1, j + 1]) + fused[i, j - 1]
            else:
                s = 0.0
                n = 0
                for di in range(-1, 2):
                    ii = i + di
                    if ii < 0 or ii >= H:
                        continue
                    for dj in range(-1, 2):
                        jj = j + dj
                        if (di == 0 and dj == 0) or jj < 0 or jj >= W:
                            continue
                        s += fused[ii, jj]
                        n += 1
            if n == 0:  # a 1 x 1 image keeps its seed
                continue
            bk = 0
            bg = gray[0, i, j]
            bd = abs(n * bg - s)
            for k in range(1, K):
                g = gray[k, i, j]
                d = abs(n * g - s)
                # nearer wins; on a tie the seed rule (larger / smaller value), then
                # lowest k. Written without branches: the choice is data-dependent
                # and mispredicted branches dominated the scan's time.
                better = (d < bd) | ((d == bd) & ((g - bg) * sign > 0.0))
                bd = d if better else bd
                bg = g if better else bg
                bk = k if better else bk
            fused[i, j] = bg
            source[i, j] = bk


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

