"""Kernels of stage 3: per-region GLCM contrast and entropy without an R x L x L array.

Regions are walked as row runs (``count_row_runs``, ``fill_row_runs``):
a run is a maximal stretch of one label in one row, and a region's runs,
in raster order, visit its pixels in raster order. Every kernel is serial
and releases the GIL; ``texfuse.glcm`` runs them on the shared pool.
"""

import numpy as np

from . import leafjit, ngjit

#: counts below this have their entropy term p ln p computed once per region
TERM_CACHE = 256
#: cells a dense region's sweep tests at once
GROUP = 8


@leafjit
def _p_ln_p(count, n_pairs, r, term, term_of):
    """p ln p of a cell holding ``count`` of ``n_pairs`` pairs; small counts' terms are kept for region r."""
    if count < TERM_CACHE:
        if term_of[count] != r:
            pr = count / n_pairs
            term[count] = pr * np.log(pr)
            term_of[count] = r
        return term[count]
    pr = count / n_pairs
    return pr * np.log(pr)


@ngjit
def count_row_runs(lo, hi, labels, counts, area):
    """counts[l] += the number of row runs of label l in rows lo..hi-1, area[l] += its pixels there."""
    W = labels.shape[1]
    for i in range(lo, hi):
        row = labels[i]
        prev = row[0]
        start = 0
        counts[prev] += 1
        for j in range(1, W):
            lab = row[j]
            if lab != prev:
                area[prev] += j - start
                counts[lab] += 1
                prev = lab
                start = j
        area[prev] += W - start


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
    run's pairs are its own pixels: no label test): per run and image, the
    pairs' cells are listed first (a loop without branches for the right
    neighbour), then counted. One L x L count matrix per image is reused
    from region to region. A small region lists the cells it touches as they
    are first touched, and reads back, sums (in that order) and clears only
    those; a region with at least L x L / 8 pixels keeps no list (a branch
    per pair costs more there than it saves) and sweeps the matrix in cell
    order, GROUP cells at a time, skipping the groups that are all empty
    (the empty cells of a group add 0.0, which leaves the sum as it is).
    Counts under ``TERM_CACHE`` have their term p ln p computed once per
    region.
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
    csum = np.zeros(K, dtype=np.int64)
    cells = np.empty(W, dtype=np.int32)  # the cells of one run's pairs in one image
    term = np.empty(TERM_CACHE)
    term_of = np.full(TERM_CACHE, -1, dtype=np.int64)
    right = dr == 0 and dc == 1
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
            j1 = run_hi[u] - 1 if right else run_hi[u]  # right: the last pixel's neighbour is not in r
            a_row = g[i]
            b_row = g[ii]
            lab = labels[ii]
            for k in range(K):
                m = 0
                cs = 0
                if right:
                    for j in range(j0, j1):
                        a = np.int32(a_row[j, k])
                        b = np.int32(a_row[j + 1, k])
                        cells[m] = a * levels + b
                        m += 1
                        cs += (a - b) * (a - b)
                else:
                    for j in range(j0, j1):
                        jj = j + dc
                        if jj < 0 or jj >= W or lab[jj] != r:
                            continue
                        a = np.int32(a_row[j, k])
                        b = np.int32(b_row[jj, k])
                        cells[m] = a * levels + b
                        m += 1
                        cs += (a - b) * (a - b)
                csum[k] += cs
                if k == 0:
                    n_pairs += m
                h = hist[k]
                if dense:
                    for s in range(m):
                        h[cells[s]] += 1
                else:
                    tk = touched[k]
                    nt = n_touched[k]
                    for s in range(m):
                        cell = cells[s]
                        if h[cell] == 0:
                            tk[nt] = cell
                            nt += 1
                        h[cell] += 1
                    n_touched[k] = nt
        for k in range(K):
            e = 0.0
            h = hist[k]
            if dense:
                term[0] = 0.0  # an empty cell's term
                term_of[0] = r
                full = n_cells - n_cells % GROUP
                for base in range(0, full, GROUP):
                    any_count = np.int32(0)
                    for cell in range(base, base + GROUP):
                        any_count |= h[cell]
                    if any_count == 0:
                        continue
                    for cell in range(base, base + GROUP):
                        e -= _p_ln_p(h[cell], n_pairs, r, term, term_of)
                        h[cell] = 0
                for cell in range(full, n_cells):
                    e -= _p_ln_p(h[cell], n_pairs, r, term, term_of)
                    h[cell] = 0
            else:
                for s in range(n_touched[k]):
                    cell = touched[k, s]
                    e -= _p_ln_p(h[cell], n_pairs, r, term, term_of)
                    h[cell] = 0
            contrast[k, r] = csum[k] / n_pairs if n_pairs > 0 else 0.0
            entropy[k, r] = e


@ngjit
def level_rows(lo, hi, values, colours, tables, levels, out):
    """out[i, j, k] = floor(clip(rint(gray_k(i, j)), 0, 255) * levels / 256), rows lo..hi-1.

    The K gray images (stored in ``values``, or computed from ``colours``
    as ``pixel_fusion.gray_row`` does) quantised for the GLCM and
    interleaved (H, W, K).
    """
    K = len(colours)  # known when compiling: the interleaving below unrolls
    W = out.shape[1]
    q = np.empty((K, W), np.uint8)
    for i in range(lo, hi):
        for k in range(K):
            dst = q[k]
            if values.shape[1] > 0:
                src = values[k, i]
                for j in range(W):
                    v = min(max(np.rint(src[j]), 0.0), 255.0)
                    dst[j] = (np.int32(v) * levels) >> 8
            else:
                t0 = tables[k, 0]
                t1 = tables[k, 1]
                t2 = tables[k, 2]
                rgb = colours[k][i].reshape(3 * W)
                for j in range(W):
                    v = (t0[rgb[3 * j]] + t1[rgb[3 * j + 1]]) + t2[rgb[3 * j + 2]]
                    v = min(max(np.rint(v), 0.0), 255.0)
                    dst[j] = (np.int32(v) * levels) >> 8
        out_row = out[i]
        for j in range(W):
            for k in range(K):
                out_row[j, k] = q[k, j]
