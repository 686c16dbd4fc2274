"""Kernels of stage 3: per-region GLCM contrast and entropy without an R x L x L array.

Regions are walked as row runs (``count_row_runs``, ``fill_row_runs``):
a run is a maximal stretch of one label in one row, and a region's runs,
in raster order, visit its pixels in raster order. Every kernel is serial
and releases the GIL; ``texfuse.glcm`` runs them on the shared pool.
"""

import numpy as np

from . import as_bytes, empty, least, llvm_inlined, most, ngjit

#: counts below this have their entropy term p ln p read from a table made once per region
TERM_CACHE = 256
#: a dense region's count matrix is swept in blocks of 2**BLOCK_SHIFT cells, skipping the unmarked ones
BLOCK_SHIFT = 4
BLOCK = 1 << BLOCK_SHIFT


@ngjit
def label_range(lo, hi, labels, out):
    """out[0], out[1] = the smallest and the largest label in rows lo..hi-1 (rows of at least one label)."""
    smallest = labels[lo, 0]
    largest = smallest
    for i in range(lo, hi):
        row = labels[i]
        for j in range(row.shape[0]):
            smallest = least(smallest, row[j])
            largest = most(largest, row[j])
    out[0] = smallest
    out[1] = largest


@ngjit
def count_row_runs(lo, hi, labels, counts, area):
    """counts[l] += the number of row runs of label l in rows lo..hi-1, area[l] += its pixels there.

    Pixels are read through an unsigned flat index (no wraparound test per
    pixel), as in ``fill_row_runs``.
    """
    W = labels.shape[1]
    if W == 0:
        return
    flat = labels.reshape(labels.size)
    one = np.uint64(1)
    for i in range(lo, hi):
        start = np.uint64(i * W)  # flat index of the current run's first pixel
        end = start + np.uint64(W)
        prev = flat[start]
        counts[prev] += 1
        at = start + one
        while at < end:
            lab = flat[at]
            if lab != prev:
                area[prev] += np.int64(at - start)
                counts[lab] += 1
                prev = lab
                start = at
            at += one
        area[prev] += np.int64(end - start)


@ngjit
def fill_row_runs(lo, hi, labels, fill, run_row, run_lo, run_hi):
    """The runs of rows lo..hi-1 placed by label: run t of label l goes to fill[l], then fill[l] += 1.

    Runs are visited in raster order, so each label's runs stay in raster order.
    """
    W = labels.shape[1]
    if W == 0:
        return
    flat = labels.reshape(labels.size)
    one = np.uint64(1)
    for i in range(lo, hi):
        row = np.uint64(i * W)
        end = row + np.uint64(W)
        start = row  # flat index of the current run's first pixel
        prev = flat[start]
        at = start + one
        while at < end:
            lab = flat[at]
            if lab != prev:
                _place_run(i, start - row, at - row, prev, fill, run_row, run_lo, run_hi)
                prev = lab
                start = at
            at += one
        _place_run(i, start - row, end - row, prev, fill, run_row, run_lo, run_hi)


@llvm_inlined
def _place_run(i, lo, hi, lab, fill, run_row, run_lo, run_hi):
    """Run (i, lo..hi-1) of label ``lab`` goes to fill[lab], then fill[lab] += 1."""
    t = fill[lab]
    run_row[t] = i
    run_lo[t] = lo
    run_hi[t] = hi
    fill[lab] = t + 1


@llvm_inlined
def _count_pair(a, b, levels, dense, shift, marked, hist, touched, n_touched):
    """Count the pair of levels (a, b) in ``hist``: a dense region marks the cell's block, a small one lists
    the cell when it is first touched. Returns the new ``n_touched`` and (a - b)^2."""
    cell = np.uint32(a * levels + b)
    if dense:
        marked[cell >> shift] = 1
    elif hist[cell] == 0:
        touched[n_touched] = cell
        n_touched += 1
    hist[cell] += 1
    return n_touched, (a - b) * (a - b)


@llvm_inlined
def _term(count, n_pairs, term):
    """p ln p of a cell holding ``count`` of ``n_pairs`` pairs (small counts from the region's table)."""
    if count < TERM_CACHE:
        return term[count]
    pr = count / n_pairs
    return pr * np.log(pr)


@ngjit
def region_features(regions, g, labels, starts, run_row, run_lo, run_hi, offset, levels, contrast, entropy):
    """Contrast and entropy of the GLCM of each region in ``regions``, in each of K images, for ``offset``.

    g : (H, W, K) gray levels, the K images interleaved (as ``level_rows``
    writes them); contrast, entropy : (K, R) outputs. ``offset``: (dr, dc),
    or None for (0, 1), the right neighbour (the default: numba then leaves
    out the code for the other offsets).
    For region r, the matrix counts the pairs (p, p + (dr, dc)) with both
    pixels in r (not symmetric) and is normalised to probabilities P. Then
    contrast = sum (i - j)^2 P(i, j) (the sum of squares in int64, exact)
    and entropy = -sum P ln P over P > 0; a region with no pair gets 0 and 0.
    The pairs come from the region's row runs (for the right neighbour a
    run's pairs are its own pixels: no label test) and are counted straight
    into one L x L count matrix, reused from image to image and region to
    region (one image at a time: the matrix stays in the core's cache).
    The entropy's terms are summed in a fixed order: a small region lists
    the cells it touches as they are first touched, and reads back, sums (in
    that order) and clears only those; a region with at least L x L / 8
    pixels keeps no list (a branch per pair costs more there than it saves)
    but marks the block of BLOCK cells each pair falls in, and sweeps the
    marked blocks in cell order (an empty cell adds 0.0, which leaves the
    sum as it is). Counts under ``TERM_CACHE`` read their term p ln p from a
    table made once per region. Cells, and the right neighbour's reads of
    ``g``, are unsigned indices (no wraparound test for negative ones).
    """
    K = g.shape[2]
    H, W = labels.shape
    n_cells = levels * levels
    dense_from = most(n_cells // 8, 1)
    max_area = 1
    for t in range(regions.shape[0]):
        r = regions[t]
        area = 0
        for u in range(starts[r], starts[r + 1]):
            area += run_hi[u] - run_lo[u]
        max_area = most(max_area, least(area, dense_from))
    n_blocks = (n_cells + BLOCK - 1) // BLOCK
    hist = empty(n_blocks * BLOCK, np.int32)
    hist[:] = 0
    marked_words = empty((n_blocks + 7) // 8, np.uint64)  # 8 block marks a word: swept 8 at once
    marked = as_bytes(marked_words)
    marked_words[:] = 0
    touched = empty(max_area, np.uint32)
    term = empty(TERM_CACHE, np.float64)
    term[:] = 0.0  # term[c] = p ln p of a cell holding c pairs; term[0] = 0.0
    shift = np.uint32(BLOCK_SHIFT)
    flat = g.reshape(g.size)
    step = np.uint64(K)
    for t in range(regions.shape[0]):
        r = regions[t]
        area = 0
        for u in range(starts[r], starts[r + 1]):
            area += run_hi[u] - run_lo[u]
        dense = area >= dense_from
        for k in range(K):
            n_pairs = np.int64(0)  # not a literal 0: numba would compile _count_pair and _term for it too
            n_touched = np.int64(0)
            csum = np.int64(0)  # int64 in Python too (NUMBA_DISABLE_JIT): NumPy 2 keeps 0 + int32 an int32
            for u in range(starts[r], starts[r + 1]):
                i = run_row[u]
                j0 = run_lo[u]
                j1 = run_hi[u]
                if offset is None:  # the right neighbour: the pairs (j - 1, j) of the run
                    n_pairs += j1 - j0 - 1
                    at = np.uint64((i * W + j0) * K + k)  # flat[at] = g[i, j, k]
                    a = np.int32(flat[at])
                    for _ in range(j0 + 1, j1):
                        at += step
                        b = np.int32(flat[at])
                        n_touched, square = _count_pair(a, b, levels, dense, shift, marked, hist, touched, n_touched)
                        csum += square
                        a = b
                else:
                    dr, dc = offset
                    ii = i + dr
                    if ii < 0 or ii >= H:
                        continue
                    a_row = g[i]
                    b_row = g[ii]
                    lab = labels[ii]
                    for j in range(j0, j1):
                        jj = j + dc
                        if jj < 0 or jj >= W or lab[jj] != r:
                            continue
                        a = np.int32(a_row[j, k])
                        b = np.int32(b_row[jj, k])
                        n_touched, square = _count_pair(a, b, levels, dense, shift, marked, hist, touched, n_touched)
                        csum += square
                        n_pairs += 1
            if k == 0:  # the same pairs, so the same n_pairs, in every image
                for c in range(1, least(TERM_CACHE, n_pairs + 1)):
                    pr = c / n_pairs
                    term[c] = pr * np.log(pr)
            e = 0.0
            if dense:
                for w in range(marked_words.shape[0]):
                    if marked_words[w] == 0:
                        continue
                    for block in range(8 * w, 8 * w + 8):
                        if marked[block] == 0:
                            continue
                        for cell in range(block * BLOCK, block * BLOCK + BLOCK):
                            e -= _term(hist[cell], n_pairs, term)
                            hist[cell] = 0
                    marked_words[w] = 0
            else:
                for s in range(n_touched):
                    cell = touched[s]
                    e -= _term(hist[cell], n_pairs, term)
                    hist[cell] = 0
            contrast[k, r] = csum / n_pairs if n_pairs > 0 else 0.0
            entropy[k, r] = e


@ngjit
def level_rows(lo, hi, values, colours, tables, levels, out):
    """out[i, j, k] = floor(clip(rint(gray_k(i, j)), 0, 255) * levels / 256), rows lo..hi-1.

    The K gray images (stored in ``values``, or computed from ``colours``
    as ``pixel_fusion.gray_row`` does when ``values`` is None) quantised
    for the GLCM and written straight into their interleaved (H, W, K)
    places. The colours and the output are read and written through
    unsigned flat indices (no wraparound test per pixel).
    """
    K = len(colours)
    W = out.shape[1]
    flat = out.reshape(out.size)
    step = np.uint64(K)
    one = np.uint64(1)
    two = np.uint64(2)
    three = np.uint64(3)
    for i in range(lo, hi):
        for k in range(K):
            at = np.uint64((i * W) * K + k)  # flat[at] = out[i, 0, k], then j by j
            if values is not None:
                src = values[k, i]
                for j in range(W):
                    v = least(most(np.rint(src[j]), 0.0), 255.0)
                    flat[at] = (np.int32(v) * levels) >> 8
                    at += step
            else:
                # the tables' products made again, as pixel_fusion.gray_row makes them (the same values)
                w0 = tables[k, 0, 1]
                w1 = tables[k, 1, 1]
                w2 = tables[k, 2, 1]
                rgb = colours[k].reshape(colours[k].size)
                c = np.uint64(i * W * 3)  # rgb[c] = colours[k][i, 0, 0], then j by j
                for _ in range(W):
                    v = (w0 * np.float64(rgb[c]) + w1 * np.float64(rgb[c + one])) + w2 * np.float64(rgb[c + two])
                    v = least(most(np.rint(v), 0.0), 255.0)
                    flat[at] = (np.int32(v) * levels) >> 8
                    at += step
                    c += three
