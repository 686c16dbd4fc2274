"""Kernels of stage 3: per-region GLCM contrast and entropy without an R x L x L array.

Regions are walked as row runs (``count_row_runs``, ``fill_row_runs``):
a run is a maximal stretch of one label in one row, and a region's runs,
in raster order, visit its pixels in raster order. Every kernel is serial
and releases the GIL; ``texfuse.glcm`` runs them on the shared pool.
"""

import numpy as np

from . import ngjit
from .pixel_fusion import gray_row

#: counts below this have their entropy term p ln p computed once per region
TERM_CACHE = 256


@ngjit
def count_row_runs(lo, hi, labels, counts):
    """counts[l] += the number of row runs of label l in rows lo..hi-1."""
    W = labels.shape[1]
    for i in range(lo, hi):
        row = labels[i]
        prev = row[0]
        counts[prev] += 1
        for j in range(1, W):
            lab = row[j]
            if lab != prev:
                counts[lab] += 1
                prev = lab


@ngjit
def fill_row_runs(lo, hi, labels, fill, run_row, run_lo, run_hi):
    """The runs of rows lo..hi-1 placed by label: run t of label l goes to fill[l], then fill[l] += 1.

    Runs are visited in raster order, so each label's runs stay in raster order.
    """
    W = labels.shape[1]
    for i in range(lo, hi):
        row = labels[i]
        start = 0
        for j in range(1, W + 1):
            if j == W or row[j] != row[start]:
                lab = row[start]
                t = fill[lab]
                run_row[t] = i
                run_lo[t] = start
                run_hi[t] = j
                fill[lab] = t + 1
                start = j


@ngjit
def region_features(regions, g, labels, starts, run_row, run_lo, run_hi, dr, dc, levels, contrast, entropy):
    """Contrast and entropy of the GLCM of each region in ``regions``, in each of K images, for (dr, dc).

    g : (H, W, K) gray levels, the K images interleaved so that one pixel's
    K values share a cache line; contrast, entropy : (K, R) outputs.
    For region r, the matrix counts the pairs (p, p + (dr, dc)) with both
    pixels in r (not symmetric) and is normalised to probabilities P. Then
    contrast = sum (i - j)^2 P(i, j) (the sum of squares in int64, exact)
    and entropy = -sum P ln P over P > 0; a region with no pair gets 0 and 0.
    The pairs come from the region's row runs (for the right neighbour a
    run's pairs are its own pixels: no label test). One L x L count matrix
    per image is reused from region to region, and only touched cells are
    read back and cleared: a small region lists them as they are first
    touched and sums in that order; a region with at least L x L / 8 pixels
    marks them in a bitmap (no branch per pair) and sums in cell order.
    Counts under ``TERM_CACHE`` have their term computed once per region.
    """
    K = g.shape[2]
    H, W = labels.shape
    n_cells = levels * levels
    dense_from = max(n_cells // 8, 1)
    max_area = 1
    for t in range(regions.shape[0]):
        r = regions[t]
        area = 0
        for u in range(starts[r], starts[r + 1]):
            area += run_hi[u] - run_lo[u]
        max_area = max(max_area, min(area, dense_from))
    hist = np.zeros((K, n_cells), dtype=np.int32)
    touched = np.empty((K, max_area), dtype=np.int32)
    n_touched = np.zeros(K, dtype=np.int64)
    n_words = (n_cells + 63) // 64
    bitmap = np.zeros((K, n_words), dtype=np.uint64)
    csum = np.zeros(K, dtype=np.int64)
    term = np.empty(TERM_CACHE)
    term_of = np.full(TERM_CACHE, -1, dtype=np.int64)
    one = np.uint64(1)
    for t in range(regions.shape[0]):
        r = regions[t]
        area = 0
        for u in range(starts[r], starts[r + 1]):
            area += run_hi[u] - run_lo[u]
        dense = area >= dense_from
        n_touched[:] = 0
        csum[:] = 0
        n_pairs = 0
        for u in range(starts[r], starts[r + 1]):
            i = run_row[u]
            ii = i + dr
            if ii < 0 or ii >= H:
                continue
            j0 = run_lo[u]
            j1 = run_hi[u]
            if dr == 0 and dc == 1:
                j1 -= 1  # the right neighbour of the run's last pixel is another region or outside
            a_row = g[i]
            b_row = g[ii]
            lab = labels[ii]
            for j in range(j0, j1):
                jj = j + dc
                if not (dr == 0 and dc == 1) and (jj < 0 or jj >= W or lab[jj] != r):
                    continue
                n_pairs += 1
                for k in range(K):
                    a = np.int64(a_row[j, k])
                    b = np.int64(b_row[jj, k])
                    cell = a * levels + b
                    if dense:
                        bitmap[k, cell >> 6] |= one << np.uint64(cell & 63)
                    elif hist[k, cell] == 0:
                        touched[k, n_touched[k]] = cell
                        n_touched[k] += 1
                    hist[k, cell] += 1
                    csum[k] += (a - b) * (a - b)
        for k in range(K):
            e = 0.0
            if dense:
                for w in range(n_words):
                    bits = bitmap[k, w]
                    if bits == 0:
                        continue
                    bitmap[k, w] = 0
                    for bit in range(64):
                        if (bits >> np.uint64(bit)) & one:
                            cell = w * 64 + bit
                            count = hist[k, cell]
                            hist[k, cell] = 0
                            if count < TERM_CACHE:
                                if term_of[count] != r:
                                    pr = count / n_pairs
                                    term[count] = pr * np.log(pr)
                                    term_of[count] = r
                                e -= term[count]
                            else:
                                pr = count / n_pairs
                                e -= pr * np.log(pr)
            else:
                for s in range(n_touched[k]):
                    cell = touched[k, s]
                    count = hist[k, cell]
                    hist[k, cell] = 0
                    if count < TERM_CACHE:
                        if term_of[count] != r:
                            pr = count / n_pairs
                            term[count] = pr * np.log(pr)
                            term_of[count] = r
                        e -= term[count]
                    else:
                        pr = count / n_pairs
                        e -= pr * np.log(pr)
            contrast[k, r] = csum[k] / n_pairs if n_pairs > 0 else 0.0
            entropy[k, r] = e


@ngjit
def level_rows(lo, hi, values, colour, tables, levels, out):
    """out[i, j, k] = floor(clip(rint(gray_k(i, j)), 0, 255) * levels / 256), rows lo..hi-1.

    The K gray images (stored, or computed from the colour stack: see
    ``pixel_fusion.gray_row``) quantised for the GLCM and interleaved (H, W, K).
    """
    K = out.shape[2]
    W = out.shape[1]
    row = np.empty((K, W))
    none = np.empty((K, 0, 0), np.bool_)
    for i in range(lo, hi):
        gray_row(values, colour, tables, False, none, i, row)
        dst = out[i]
        for k in range(K):
            src = row[k]
            for j in range(W):
                v = min(max(np.rint(src[j]), 0.0), 255.0)
                dst[j, k] = (np.int64(v) * levels) // 256
