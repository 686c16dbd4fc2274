"""Kernels of stage 2: arrows and dams, label renumbering."""

import numpy as np
from numba import prange

from . import ngjit, parjit


@parjit
def dam_pixels(q, threshold, dams):
    """dams[i, j] = True where more than ``threshold`` 8-neighbours have a smaller Q.

    Every pixel sends an arrow to each 8-neighbour with a greater Q, so pixel p
    receives one arrow per lower neighbour. Outside the image Q is replicated
    from the nearest border pixel (coordinates clamped), as in the mean filter.
    """
    H, W = q.shape
    for i in prange(H):
        for j in range(W):
            qp = q[i, j]
            arrows = 0
            for di in range(-1, 2):
                ii = min(max(i + di, 0), H - 1)
                for dj in range(-1, 2):
                    if di == 0 and dj == 0:
                        continue
                    jj = min(max(j + dj, 0), W - 1)
                    if q[ii, jj] < qp:
                        arrows += 1
            dams[i, j] = arrows > threshold


@parjit
def label_sizes(labels, n_blocks, sizes):
    """sizes[l] = number of pixels with label l, counted in ``n_blocks`` parallel row blocks."""
    H, W = labels.shape
    counts = np.zeros((n_blocks, sizes.size), dtype=np.int64)
    step = (H + n_blocks - 1) // n_blocks
    for b in prange(n_blocks):
        for i in range(b * step, min(H, (b + 1) * step)):
            for j in range(W):
                counts[b, labels[i, j]] += 1
    sizes[:] = 0
    for b in range(n_blocks):
        sizes += counts[b]


@parjit
def kept_mask(labels, keep, kept):
    """kept[i, j] = keep[labels[i, j]]; returns the number of pixels not kept."""
    H, W = labels.shape
    dropped = 0
    for i in prange(H):
        for j in range(W):
            k = keep[labels[i, j]]
            kept[i, j] = k
            dropped += 0 if k else 1
    return dropped


@ngjit
def first_seen_order(labels, n_labels, new_id):
    """new_id[l] = rank of label l by the raster position of its first pixel; -1 if absent.

    Returns the number of labels present.
    """
    for l in range(n_labels):
        new_id[l] = -1
    count = 0
    flat = labels.ravel()
    for p in range(flat.size):
        l = flat[p]
        if new_id[l] < 0:
            new_id[l] = count
            count += 1
    return count


@parjit
def relabel(labels, new_id, out):
    """out = new_id[labels], row-parallel."""
    H, W = labels.shape
    for i in prange(H):
        for j in range(W):
            out[i, j] = new_id[labels[i, j]]


@ngjit
def mean_row(src, i0, i1, i2, dst, d):
    """dst[d, j] = (sum of src[i0 | i1 | i2, j - 1 .. j + 1], columns replicated) / 9, in row-major order."""
    W = src.shape[1]
    for j in range(W):
        j0 = max(j - 1, 0)
        j2 = min(j + 1, W - 1)
        s = (src[i0, j0] + src[i0, j] + src[i0, j2]
             + src[i1, j0] + src[i1, j] + src[i1, j2]
             + src[i2, j0] + src[i2, j] + src[i2, j2])
        dst[d, j] = s / 9.0


@ngjit
def level(v, levels):
    """floor(levels * v / 255 + 1e-9), clipped to 0..255 (paper eq. 2)."""
    return min(max(np.floor(levels * v / 255.0 + 1e-9), 0.0), 255.0)


@parjit
def mean3x3(src, dst):
    """dst = 3 x 3 mean of src (paper eq. 1), borders replicated: (sum of the 9 values) / 9."""
    H, W = src.shape
    for i in prange(H):
        mean_row(src, max(i - 1, 0), i, min(i + 1, H - 1), dst, i)


@parjit
def smooth_reduce(src, passes, levels, block, q):
    """q = reduce_levels(mean3x3 applied ``passes`` times to src), without the full-size smoothed images.

    Each block of ``block`` output rows is smoothed in two small row buffers,
    with ``passes`` halo rows recomputed per side; the sums and borders are
    those of ``mean3x3`` (replicated at the image border at every pass), so the
    result equals the full-size passes exactly.
    """
    H, W = src.shape
    n_blocks = (H + block - 1) // block
    for bi in prange(n_blocks):
        r0 = bi * block
        r1 = min(H, r0 + block)
        lo = max(0, r0 - passes)
        hi = min(H, r1 + passes)
        a = np.empty((hi - lo, W), dtype=np.float64)
        b = np.empty((hi - lo, W), dtype=np.float64)
        for i in range(lo, hi):
            for j in range(W):
                a[i - lo, j] = src[i, j]
        for k in range(1, passes + 1):
            nlo = max(0, r0 - (passes - k))
            nhi = min(H, r1 + (passes - k))
            for i in range(nlo, nhi):
                mean_row(a, max(i - 1, 0) - lo, i - lo, min(i + 1, H - 1) - lo, b, i - lo)
            a, b = b, a
        for i in range(r0, r1):
            for j in range(W):
                q[i, j] = level(a[i - lo, j], levels)


@parjit
def reduce_levels(smoothed, levels, q):
    """q = floor(levels * P / 255 + 1e-9), clipped to 0..255 (paper eq. 2)."""
    H, W = smoothed.shape
    for i in prange(H):
        for j in range(W):
            q[i, j] = level(smoothed[i, j], levels)


@parjit
def nearest_kept_rows(kept, n_chunks, feat):
    """Pass 1 of the feature transform: per column, the row of the nearest kept pixel.

    ``kept`` (H, W) bool marks the pixels that keep their label. Ties go to the upper row, as
    in scipy's ``distance_transform_edt``; -1 where the column has none.
    """
    H, W = kept.shape
    step = (W + n_chunks - 1) // n_chunks
    for c in prange(n_chunks):
        j0 = c * step
        j1 = min(W, j0 + step)
        if j0 >= j1:
            continue
        for j in range(j0, j1):
            feat[0, j] = 0 if kept[0, j] else -1
        for i in range(1, H):  # nearest kept row above (or at) i
            for j in range(j0, j1):
                feat[i, j] = i if kept[i, j] else feat[i - 1, j]
        below = np.full(j1 - j0, -1, dtype=np.int64)
        for i in range(H - 1, -1, -1):  # nearest kept row below i, if nearer
            for j in range(j0, j1):
                if kept[i, j]:
                    below[j - j0] = i
                b = below[j - j0]
                a = feat[i, j]
                if b >= 0 and (a < 0 or (b - i) * (b - i) < (i - a) * (i - a)):
                    feat[i, j] = b


@parjit
def fill_from_nearest(labels, kept, feat, out):
    """Pass 2 of the feature transform, per row, then the fill.

    Each pixel that is not kept takes the label of its nearest kept pixel
    (Euclidean), found among the column-nearest rows ``feat`` of pass 1 by
    the lower envelope of parabolas (Maurer et al. 2003), with the same
    comparisons, hence the same ties, as scipy's ``distance_transform_edt``.
    """
    H, W = labels.shape
    for i in prange(H):
        todo = 0
        for col in range(W):
            if kept[i, col]:
                out[i, col] = labels[i, col]
            else:
                todo += 1
        if todo == 0:
            continue
        g = np.empty(W, dtype=np.int64)  # columns on the lower envelope
        gw = np.empty(W, dtype=np.float64)  # their squared row distance to row i
        n = -1
        for col in range(W):
            fr = feat[i, col]
            if fr < 0:
                continue
            wR = float(fr - i) * float(fr - i)
            while n >= 1:
                a = float(g[n] - g[n - 1])
                b = float(col - g[n])
                c = a + b
                if c * gw[n] - b * gw[n - 1] - a * wR - a * b * c <= 0.0:
                    break
                n -= 1
            n += 1
            g[n] = col
            gw[n] = wR
        # the nearest envelope column never moves left as col grows, so kept
        # pixels can be skipped without changing any answer (or tie)
        l = 0
        for col in range(W):
            if kept[i, col]:
                continue
            dc = float(g[l] - col)
            d1 = dc * dc + gw[l]
            while l < n:
                dc2 = float(g[l + 1] - col)
                d2 = dc2 * dc2 + gw[l + 1]
                if d1 <= d2:
                    break
                d1 = d2
                l += 1
            out[i, col] = labels[feat[i, g[l]], g[l]]
