"""Kernels of stage 3: per-region GLCM contrast and entropy without an R x L x L array."""

import numpy as np
from numba import prange

from . import parjit


@parjit
def group_pixels(labels, n_regions, n_blocks, starts, order):
    """Counting sort of the flat pixel indices by label, in ``n_blocks`` parallel row blocks.

    Region r's pixels are ``order[starts[r]:starts[r + 1]]``, in raster order
    (block b's pixels of region r are placed after those of blocks < b).
    """
    flat = labels.ravel()
    n = flat.size
    step = (n + n_blocks - 1) // n_blocks
    counts = np.zeros((n_blocks, n_regions), dtype=np.int64)
    for b in prange(n_blocks):
        for p in range(b * step, min(n, (b + 1) * step)):
            counts[b, flat[p]] += 1
    # offsets: region-major, block-minor
    starts[0] = 0
    total = 0
    for r in range(n_regions):
        for b in range(n_blocks):
            c = counts[b, r]
            counts[b, r] = total
            total += c
        starts[r + 1] = total
    for b in prange(n_blocks):
        fill = counts[b]
        for p in range(b * step, min(n, (b + 1) * step)):
            r = flat[p]
            order[fill[r]] = p
            fill[r] += 1


@parjit
def region_glcm_features(g, labels, starts, order, dr, dc, levels, n_chunks, contrast, entropy):
    """Contrast and entropy of each region's GLCM in each of K images, for the offset (dr, dc).

    g : (H, W, K) gray levels, the K images interleaved so that one pixel's
    K values share a cache line; contrast, entropy : (K, R) outputs.
    For region r, the matrix counts the pairs (p, p + (dr, dc)) with both
    pixels in r (not symmetric) and is normalised to probabilities P. Then
    contrast = sum (i - j)^2 P(i, j) and entropy = -sum P ln P over P > 0;
    a region with no pair gets 0 and 0. One L x L count matrix per image and
    chunk of regions is reused, and the K images share the walk over the
    region's pixel pairs. A small region lists the cells it touched, to read
    and clear only those; a region with at least L x L / 8 pixels skips that
    bookkeeping (a branch per pair) and sweeps the whole matrix instead.
    """
    K = g.shape[2]
    H, W = labels.shape
    n_regions = starts.size - 1
    n_cells = levels * levels
    dense_from = max(n_cells // 8, 1)
    max_area = 0
    for r in range(n_regions):
        max_area = max(max_area, starts[r + 1] - starts[r])
    for c in prange(n_chunks):
        hist = np.zeros((K, n_cells), dtype=np.int32)
        touched = np.empty((K, max(min(max_area, dense_from), 1)), dtype=np.int32)
        n_touched = np.zeros(K, dtype=np.int64)
        csum = np.zeros(K, dtype=np.float64)
        for r in range(c, n_regions, n_chunks):
            dense = starts[r + 1] - starts[r] >= dense_from
            n_touched[:] = 0
            csum[:] = 0.0
            n_pairs = 0
            for t in range(starts[r], starts[r + 1]):
                p = order[t]
                i = p // W
                j = p - i * W
                ii = i + dr
                jj = j + dc
                if ii < 0 or ii >= H or jj < 0 or jj >= W or labels[ii, jj] != r:
                    continue
                n_pairs += 1
                for k in range(K):
                    a = np.int32(g[i, j, k])
                    b = np.int32(g[ii, jj, k])
                    cell = a * levels + b
                    if not dense and hist[k, cell] == 0:
                        touched[k, n_touched[k]] = cell
                        n_touched[k] += 1
                    hist[k, cell] += 1
                    csum[k] += (a - b) * (a - b)
            for k in range(K):
                e = 0.0
                if dense:
                    for cell in range(n_cells):
                        count = hist[k, cell]
                        if count > 0:
                            pr = count / n_pairs
                            e -= pr * np.log(pr)
                            hist[k, cell] = 0
                else:
                    for t in range(n_touched[k]):
                        pr = hist[k, touched[k, t]] / n_pairs
                        e -= pr * np.log(pr)
                        hist[k, touched[k, t]] = 0
                contrast[k, r] = csum[k] / n_pairs if n_pairs > 0 else 0.0
                entropy[k, r] = e


@parjit
def gray_levels(gray, levels, out):
    """out[i, j, k] = floor(clip(rint(gray[k, i, j]), 0, 255) * levels / 256).

    The K gray images (K, H, W) quantised for the GLCM and interleaved (H, W, K).
    """
    K, H, W = gray.shape
    for i in prange(H):
        for j in range(W):
            for k in range(K):
                v = min(max(np.rint(gray[k, i, j]), 0.0), 255.0)
                out[i, j, k] = (np.int64(v) * levels) // 256
