"""Kernels of stage 2: smoothing and level reduction, dams and their closing, labelling, filling.

Every kernel is serial and releases the GIL; ``texfuse.segmentation`` runs
them over row ranges or bands on the shared pool. Inner loops
read 1-D row views and handle the border columns apart, so that they are
vector code without clamped indices.
"""

import numpy as np

from . import empty, inlined, leafjit, least, most, ngjit
from .pixel_fusion import picked_gray_row


# --------------------------------------------------------------------------- smoothing (eq. 1-2)

@leafjit
def mean_row(a0, a1, a2, out):
    """out[j] = (the 3 x 3 neighbourhood of column j in rows a0, a1, a2, summed row by row) / 9.

    Columns are replicated at the row ends; the nine values are added in
    row-major order, as ``tests/reference.mean3x3``.
    """
    W = out.shape[0]
    for j in range(1, W - 1):
        out[j] = (a0[j - 1] + a0[j] + a0[j + 1] + a1[j - 1] + a1[j] + a1[j + 1]
                  + a2[j - 1] + a2[j] + a2[j + 1]) / 9.0
    for j in range(0, W, most(W - 1, 1)):  # the two border columns (one when W == 1)
        j0 = most(j - 1, 0)
        j2 = least(j + 1, W - 1)
        out[j] = (a0[j0] + a0[j] + a0[j2] + a1[j0] + a1[j] + a1[j2] + a2[j0] + a2[j] + a2[j2]) / 9.0


@leafjit
def level(v, levels):
    """floor(levels * v / 255 + 1e-9), clipped to 0..255 (paper eq. 2)."""
    return least(most(np.floor(levels * v / 255.0 + 1e-9), 0.0), 255.0)


@ngjit
def smooth_reduce_rows(lo, hi, plain, values, colour, tables, index, passes, levels, smoothed, q):
    """Rows lo..hi-1 of the gray image smoothed ``passes`` times (eq. 1) and reduced (eq. 2).

    The gray rows are ``plain[i]`` when ``plain`` is not None, else the
    gray of the inputs picked by ``index`` (``pixel_fusion.picked_gray_row``;
    ``values`` to ``index`` are not read with ``plain``).
    Each pass is the 3 x 3 mean with replicated borders. The rows stream
    through three-row rings, one per pass, each row computed once: pass p's
    row m is made as soon as pass p - 1's row m + 1 exists. Writes
    ``smoothed[i]`` and ``q[i]``, each when it is not None (the code for
    what is None is left out); returns the number of non-finite gray values
    read.
    """
    # numba leaves out the code under ``if x is not None`` when x is None, and compiles it when x is an
    # array: so each such branch reads only its own x
    H = W = 0
    if smoothed is not None:
        H, W = smoothed.shape
    if q is not None:
        H, W = q.shape
    ring = empty((passes + 1, 3, W), np.float64)
    bad = 0
    first = most(0, lo - passes)
    for r in range(first, hi + passes):
        if r < least(H, hi + passes):  # pass 0: the gray row r
            row = ring[0, r % 3]
            if plain is not None:
                src = plain[r]
                for j in range(W):
                    row[j] = src[j]
                for j in range(W):
                    bad += 0 if np.isfinite(row[j]) else 1
            else:
                picked_gray_row(values, colour, tables, index, r, row)
        for p in range(1, passes + 1):
            m = r - p  # pass p's row m needs pass p - 1's rows m - 1, m, m + 1 (clamped)
            if m < most(0, lo - (passes - p)) or m > least(H - 1, hi - 1 + passes - p):
                continue
            mean_row(ring[p - 1, most(m - 1, 0) % 3], ring[p - 1, m % 3], ring[p - 1, least(m + 1, H - 1) % 3],
                     ring[p, m % 3])
        m = r - passes
        if lo <= m < hi:
            row = ring[passes, m % 3]
            if smoothed is not None:
                out = smoothed[m]
                for j in range(W):
                    out[j] = row[j]
            if q is not None:
                out_q = q[m]
                for j in range(W):
                    out_q[j] = level(row[j], levels)
    return bad


@ngjit
def reduce_rows(lo, hi, smoothed, levels, q):
    """q = floor(levels * P / 255 + 1e-9), clipped to 0..255 (paper eq. 2), rows lo..hi-1."""
    W = q.shape[1]
    for i in range(lo, hi):
        src = smoothed[i]
        out = q[i]
        for j in range(W):
            out[j] = level(src[j], levels)


# --------------------------------------------------------------------------- dams (arrows) and closing

@inlined
def raw_dam_row(q, i, threshold, out):
    """out[j] = 1 where pixel (i, j) has more than ``threshold`` lower 8-neighbours (Q replicated outside).

    Every pixel sends an arrow to each 8-neighbour with a greater Q, so a
    pixel receives one arrow per lower neighbour. Inside the row the count
    (at most 8) and the threshold (clipped to 0..8) are uint8, so the loop
    is vector code on 32 pixels at once (in int32 it ran on 8, 16 times slower).
    """
    H, W = q.shape
    a = q[most(i - 1, 0)]
    b = q[i]
    c = q[least(i + 1, H - 1)]
    if threshold < 0:
        out[:] = 1
        return
    t = np.uint8(least(threshold, 8))
    one = np.uint8(1)
    zero = np.uint8(0)
    for j in range(1, W - 1):
        v = b[j]
        n = np.uint8((one if a[j - 1] < v else zero) + (one if a[j] < v else zero) + (one if a[j + 1] < v else zero)
                     + (one if b[j - 1] < v else zero) + (one if b[j + 1] < v else zero)
                     + (one if c[j - 1] < v else zero) + (one if c[j] < v else zero) + (one if c[j + 1] < v else zero))
        out[j] = n > t
    for j in range(0, W, most(W - 1, 1)):  # the two border columns (one when W == 1)
        j0 = most(j - 1, 0)
        j2 = least(j + 1, W - 1)
        v = b[j]
        n = (np.int32(a[j0] < v) + np.int32(a[j] < v) + np.int32(a[j2] < v) + np.int32(b[j0] < v)
             + np.int32(b[j2] < v) + np.int32(c[j0] < v) + np.int32(c[j] < v) + np.int32(c[j2] < v))
        out[j] = n > threshold


@inlined
def widen_row(row, width, tmp):
    """Dilate a 0/1 row by ``width`` columns each side (``width`` 3-wide ORs, inside the row)."""
    W = row.shape[0]
    for _ in range(width):
        for j in range(W):
            tmp[j] = row[j]
        for j in range(1, W - 1):
            row[j] = tmp[j - 1] | tmp[j] | tmp[j + 1]
        if W > 1:
            row[0] = tmp[0] | tmp[1]
            row[W - 1] = tmp[W - 2] | tmp[W - 1]


@ngjit
def dam_rows(lo, hi, q, threshold, width, dams):
    """Rows lo..hi-1 of the closed dam mask: the dam pixels dilated ``width`` times by a 3 x 3 square.

    ``width`` 3 x 3 dilations (outside the image is not a dam) are one
    (2 width + 1)-square dilation, done as a row dilation and then an OR of
    the 2 width + 1 rows around: the dam rows stream through a ring of
    2 width + 1 widened rows, each computed once.
    """
    H, W = q.shape
    span = 2 * width + 1
    ring = empty((span, W), np.uint8)
    ring[:] = 0
    tmp = empty(W, np.uint8)
    for r in range(most(0, lo - width), least(H, hi + width)):
        row = ring[r % span]
        raw_dam_row(q, r, threshold, row)
        widen_row(row, width, tmp)
        m = r - width  # its rows m - width .. m + width (inside the image) are in the ring now
        if r == least(H, hi + width) - 1:
            last = hi - 1  # the bottom rows: no more rows below
        else:
            last = m
        for i in range(most(lo, m), last + 1):
            if i < lo:
                continue
            out = dams[i]
            for j in range(W):
                out[j] = False
            for rr in range(most(0, i - width), least(H - 1, i + width) + 1):
                src = ring[rr % span]
                for j in range(W):
                    out[j] |= src[j] != 0


# --------------------------------------------------------------------------- labelling (4-connected runs)

@ngjit
def count_runs(lo, hi, dams):
    """The number of runs of non-dam pixels in rows lo..hi-1."""
    W = dams.shape[1]
    n = 0
    for i in range(lo, hi):
        row = dams[i]
        n += 0 if row[0] else 1
        for j in range(1, W):
            n += 1 if (row[j - 1] and not row[j]) else 0
    return n


@ngjit
def find_runs(lo, hi, dams, first, row_start, run_lo, run_hi):
    """The runs of non-dam pixels of rows lo..hi-1, numbered from ``first`` in raster order.

    Row i's runs are ``row_start[i] .. row_start[i + 1] - 1``; run r covers
    columns run_lo[r] .. run_hi[r] - 1.
    """
    W = dams.shape[1]
    r = first
    for i in range(lo, hi):
        row_start[i] = r
        row = dams[i]
        j = 0
        while j < W:
            while j < W and row[j]:
                j += 1
            if j == W:
                break
            run_lo[r] = j
            while j < W and not row[j]:
                j += 1
            run_hi[r] = j
            r += 1
    if hi == row_start.shape[0] - 1:
        row_start[hi] = r


@ngjit
def join_rows(parent, row_start, run_lo, run_hi, i):
    """Union every run of row i with the runs of row i - 1 it touches (4-connectivity).

    The root of a set is its first run in raster order (the smaller index
    wins), so the roots come in the order of each region's first pixel.
    """
    a = row_start[i - 1]
    a_end = row_start[i]
    b = row_start[i]
    b_end = row_start[i + 1]
    while a < a_end and b < b_end:
        if run_lo[a] < run_hi[b] and run_lo[b] < run_hi[a]:  # the columns overlap
            ra = a  # the roots, halving the paths (written out: a call per union is slow)
            while parent[ra] != ra:
                parent[ra] = parent[parent[ra]]
                ra = parent[ra]
            rb = b
            while parent[rb] != rb:
                parent[rb] = parent[parent[rb]]
                rb = parent[rb]
            if ra < rb:
                parent[rb] = ra
            elif rb < ra:
                parent[ra] = rb
        if run_hi[a] < run_hi[b]:
            a += 1
        else:
            b += 1


@ngjit
def join_band(lo, hi, parent, row_start, run_lo, run_hi):
    """Union the runs of rows lo..hi-1 with the rows above them inside the band."""
    for r in range(row_start[lo], row_start[hi]):
        parent[r] = r
    for i in range(lo + 1, hi):
        join_rows(parent, row_start, run_lo, run_hi, i)


@ngjit
def resolve_runs(parent, run_lo, run_hi, row_start, final, sizes, first_pixel, W):
    """final[r]: the region of run r, 1..n in raster order of the regions' first pixels.

    Also sizes[l] (pixels) and first_pixel[l] (flat index of its first pixel)
    of every region l (index 0, the dams, is left alone). Returns n.
    """
    n = 0
    i = 0
    for r in range(parent.shape[0]):
        while row_start[i + 1] <= r:
            i += 1
        root = r
        while parent[root] != root:
            parent[root] = parent[parent[root]]
            root = parent[root]
        if root == r:
            n += 1
            final[r] = n
            sizes[n] = 0
            first_pixel[n] = i * W + run_lo[r]
        else:
            final[r] = final[root]
        sizes[final[r]] += run_hi[r] - run_lo[r]
    return n


@ngjit
def write_labels(lo, hi, row_start, run_lo, run_hi, final, lut, labels):
    """Rows lo..hi-1 of the label map: lut[final[r]] over run r, lut[0] elsewhere (the dams)."""
    W = labels.shape[1]
    for i in range(lo, hi):
        out = labels[i]
        d = lut[0]
        j = 0
        for r in range(row_start[i], row_start[i + 1]):
            for jj in range(j, run_lo[r]):
                out[jj] = d
            lab = lut[final[r]]
            for jj in range(run_lo[r], run_hi[r]):
                out[jj] = lab
            j = run_hi[r]
        for jj in range(j, W):
            out[jj] = d


@ngjit
def label_stats(lo, hi, labels, sizes, first_pixel):
    """sizes[l] += pixels of label l in rows lo..hi-1; first_pixel[l] = min(its first flat index there).

    ``labels`` is C-contiguous (H, W): flat index p is pixel (p // W, p % W).
    """
    flat = labels.reshape(-1)
    for p in range(lo * labels.shape[1], hi * labels.shape[1]):
        lab = flat[p]
        sizes[lab] += 1
        first_pixel[lab] = least(first_pixel[lab], p)


@ngjit
def map_rows(lo, hi, labels, lut, out):
    """out[i] = lut[labels[i]] for rows lo..hi-1 (in place when out is labels); both C-contiguous (H, W)."""
    src, dst = labels.reshape(-1), out.reshape(-1)
    for p in range(lo * labels.shape[1], hi * labels.shape[1]):
        dst[p] = lut[src[p]]


# --------------------------------------------------------------------------- filling (nearest kept pixel)

@ngjit
def mark_below(lo, hi, labels, first, last):
    """Pass 1 of the fill, upwards over rows lo..hi-1: mark each pixel to fill with the nearest kept row below.

    A pixel that is not kept (label -1) becomes -2 - b, b the first row
    below it in rows lo..hi-1 with a kept pixel (``labels >= 0``) in its
    column, H for none there. Also first[j] and last[j], the first and the
    last such row of column j (H and -1 for none), which ``fill_rows``
    needs from the other bands. Vector code.
    """
    H, W = labels.shape
    first[:] = H
    last[:] = -1
    for i in range(hi - 1, lo - 1, -1):
        row = labels[i]
        for j in range(W):
            if row[j] < 0:
                row[j] = -2 - first[j]
            else:
                first[j] = i
                last[j] = i if last[j] < 0 else last[j]


@ngjit
def fill_rows(lo, hi, labels, above, below, first_fill):
    """The fill of rows lo..hi-1 after ``mark_below``, in place: each marked pixel takes its nearest kept pixel's label.

    Nearest is Euclidean, by the two passes of Maurer et al. (2003) with the
    comparisons, hence the ties, of scipy's ``distance_transform_edt``. Pass
    1 per column, the nearest kept row (ties to the upper row), ends here as
    the rows stream downwards: ``above[j]`` is the last kept row above in
    column j (-1 for none; on entry the one above row lo), the mark the
    nearest below in the band, else ``below[j]``, the first below row hi - 1
    (H for none). Pass 2, per row, is the lower envelope of parabolas, gap
    by gap: a gap is a stretch of pixels that are not kept, and the kept
    pixels that bound it in the row (at distance 0 from their own column's
    parabola) are never taken off the envelope and are strictly nearer to
    the gap than any site beyond them, so the envelope of the columns from
    one bound to the other gives the same answers, and ties, as the whole
    row's; kept stretches cost one test a pixel. Only kept pixels are read
    outside rows lo..hi-1, and only pixels that are not kept are written, so
    bands of rows can be filled at once in place. ``first_fill[l]`` becomes
    the first flat index filled with label l here.
    """
    H, W = labels.shape
    fi = empty(W, np.int64)  # pass 1's row i: the row of each column's nearest kept pixel, -1 for none
    g = empty(W, np.int64)  # columns on the lower envelope
    gw = empty(W, np.int64)  # their squared row distance to row i
    for i in range(lo, hi):
        row = labels[i]
        for j in range(W):  # vector code
            v = row[j]
            a = above[j]
            b = np.int64(-2 - v)
            b = below[j] if b == H else b
            nearer = (b < H) & ((a < 0) | (b - i < i - a))  # a < i < b: no products needed
            fi[j] = i if v >= 0 else (b if nearer else a)
            above[j] = i if v >= 0 else a
        x = 0
        while x < W:
            while x < W and fi[x] == i:  # kept
                x += 1
            if x == W:
                break
            gap_lo = x
            while x < W and fi[x] != i:
                x += 1
            gap_hi = x  # the gap is gap_lo .. gap_hi - 1; its bounds gap_lo - 1 and gap_hi, if inside
            # scipy computes these in float64; every quantity is an integer below 2^53 (W^3, W H^2),
            # so integer arithmetic makes the same comparisons, hence the same ties
            n = -1
            for col in range(most(gap_lo - 1, 0), least(gap_hi, W - 1) + 1):
                fr = fi[col]
                if fr < 0:
                    continue
                wR = (fr - i) * (fr - i)
                while n >= 1:
                    a = g[n] - g[n - 1]
                    b = col - g[n]
                    c = a + b
                    if c * gw[n] - b * gw[n - 1] - a * wR - a * b * c <= 0:
                        break
                    n -= 1
                n += 1
                g[n] = col
                gw[n] = wR
            # column x takes envelope entry l, the first one with x <= s_l, where s_l is the last
            # column at most as far from entry l as from entry l + 1 (exact integer division): the
            # comparisons of scipy's scan over the columns, made once per span of one entry
            l = 0
            col = gap_lo
            while col < gap_hi:
                s = W
                while l < n:
                    g0 = g[l]
                    g1 = g[l + 1]
                    s = (g1 * g1 - g0 * g0 + gw[l + 1] - gw[l]) // (2 * (g1 - g0))
                    if col <= s:
                        break
                    l += 1
                end = gap_hi if l == n else least(gap_hi, s + 1)
                lab = labels[fi[g[l]], g[l]]
                for c in range(col, end):
                    row[c] = lab
                if first_fill[lab] < 0:
                    first_fill[lab] = i * W + col
                col = end
