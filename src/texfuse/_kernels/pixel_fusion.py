"""Kernels of stage 1: the variance scan, the classic rules, the colour gather and the luma.

The K inputs in colour come as a tuple ``colours`` of K (H, W, 3) uint8
arrays (the inputs themselves when they are 8-bit RGB: no stack is copied);
its length K is part of the kernels' type, so K is a constant when a kernel
compiles (one version per K, each cached). Gray values are never stored for
8-bit inputs: a row of the K gray images is made when it is needed
(``gray_row``) from the colours and per-input tables ``tables[k, c, v] =
weight_c * v`` (BT.601 weights, or 1, 0, 0 for a gray input), as
``(tables[k, 0, R] + tables[k, 1, G]) + tables[k, 2, B]`` (``gray_row``
makes the products again from the weights ``tables[k, c, 1]``): the same
products and sums, in the same order, as ``luma``, so the same float64
values bit for bit. For 16-bit inputs the float64 gray stack is kept
(``values``) and rows are copied from it. A kernel tells the two apart by
``values is None``.

Options a kernel may go without are None rather than empty stand-ins: no
stored gray values, no ``valid`` mask, no ``negate``, no ``intermediate``
to gather into. numba compiles a kernel once for each combination it is
called with (each cached), and leaves out the code of the branches that
combination never takes: for the common case, 8-bit inputs and no mask,
``gray_row`` is half the code to compile.

Every kernel here is serial and releases the GIL; ``texfuse.pixel_fusion``
runs them over row ranges or bands on the shared pool (``texfuse._threads``).
"""

import numpy as np
from . import empty, leafjit, llvm_inlined, ngjit


@leafjit
def gray_row(values, colours, tables, negate, valid, i, out):
    """out[k, j] = the gray value of input k at (i, j), negated when ``negate`` (True or None; out: (K, W)).

    ``values``: the stored gray images (K, H, W), or None (computed from
    ``colours``). Where ``valid[k, i, j]`` is False (``valid`` is None when
    every input is valid everywhere) it is -inf: never the seed, never nearest.
    """
    K, W = out.shape
    for k in range(K):
        dst = out[k]
        if values is not None:
            src = values[k, i]
            if negate is not None:
                for j in range(W):
                    dst[j] = -src[j]
            else:
                for j in range(W):
                    dst[j] = src[j]
        else:
            # the tables' products made again: tables[k, c, v] is w_c * v, w_c is tables[k, c, 1], and
            # the products are vector code where the look-ups are not (twice as fast)
            w0 = tables[k, 0, 1]
            w1 = tables[k, 1, 1]
            w2 = tables[k, 2, 1]
            rgb = colours[k][i].reshape(3 * W)
            if negate is not None:  # (-a - b) - c == -((a + b) + c): rounding is symmetric
                for j in range(W):
                    dst[j] = (-(w0 * np.float64(rgb[3 * j])) - w1 * np.float64(rgb[3 * j + 1])) \
                        - w2 * np.float64(rgb[3 * j + 2])
            else:
                for j in range(W):
                    dst[j] = (w0 * np.float64(rgb[3 * j]) + w1 * np.float64(rgb[3 * j + 1])) \
                        + w2 * np.float64(rgb[3 * j + 2])
        if k > 0 and valid is not None:
            ok = valid[k, i]
            for j in range(W):
                dst[j] = dst[j] if ok[j] else -np.inf


@leafjit
def seed_row(g, out_f, out_s, ks):
    """The seed of a row: out_f[j] = max over k of g[k, j], out_s[j] its lowest k (ks: see ``scan_band``)."""
    K = len(ks)
    W = out_f.shape[0]
    for j in range(W):
        best = g[0, j]
        bk = 0
        for k in range(1, K):
            gk = g[k, j]
            better = gk > best  # strictly larger: ties keep the lowest k
            best = gk if better else best
            bk = k if better else bk
        out_f[j] = best
        out_s[j] = bk


@llvm_inlined
def _add_three(s, n, row, j):
    """``s + row[j - 1] + row[j] + row[j + 1]`` (those inside the row, added in that order), and n + their number."""
    if j > 0:
        s += row[j - 1]
        n += 1
    s += row[j]
    n += 1
    if j + 1 < row.shape[0]:
        s += row[j + 1]
        n += 1
    return s, n


@leafjit
def neighbour_sums(prev, has_prev, cur, nxt, has_next, base, count):
    """base[j]: the sum of pixel j's neighbours but the left one; count[j]: the neighbours' number.

    Inner pixels add ``prev[j-1] + prev[j] + prev[j+1] + cur[j+1] + nxt[j-1]
    + nxt[j] + nxt[j+1]`` in that order; border pixels start from 0.0 and
    skip what lies outside (the count includes the left neighbour when there
    is one). The left neighbour, added last, makes the sum of the sequential
    scan exactly.
    """
    W = cur.shape[0]
    step = 1
    if has_prev and has_next and W > 2:
        for j in range(1, W - 1):
            base[j] = prev[j - 1] + prev[j] + prev[j + 1] + cur[j + 1] + nxt[j - 1] + nxt[j] + nxt[j + 1]
            count[j] = 8.0
        step = W - 1  # only the two border columns below
    for j in range(0, W, step):
        s = 0.0
        n = 1 if j > 0 else 0  # the left neighbour
        if has_prev:
            s, n = _add_three(s, n, prev, j)
        if j + 1 < W:
            s += cur[j + 1]
            n += 1
        if has_next:
            s, n = _add_three(s, n, nxt, j)
        base[j] = s
        count[j] = n


@llvm_inlined
def _nearest(g, n, j, s, K):
    """The k with the least |n g[k, j] - s|, ties to the larger g[k, j], then to the lowest k."""
    bd = abs(n * g[0, j] - s)
    bg = g[0, j]
    bk = 0
    for k in range(1, K):
        d = abs(n * g[k, j] - s)
        gk = g[k, j]
        better = (d < bd) | ((d == bd) & (gk > bg))
        bd = d if better else bd
        bg = gk if better else bg
        bk = k if better else bk
    return bk


@leafjit
def choices_after(base, count, g, bits, word, ks):
    """The input chosen at pixel j for each input the left neighbour can take, packed into ``word``.

    Pixel j takes the k with the least |n g_k - (base_j + g_left)| (n:
    ``count[j]``, g_left the left neighbour's value, ``g[left, j - 1]``), ties
    to the larger g_k, then to the lowest k: the test of the sequential scan.
    The choice after ``left`` is put in bits ``bits * (left % per)`` and up
    of ``word[(left // per) * W + j]``, per = 64 // bits (columns 1..W-1).
    K = len(ks) is known when compiling: with one word (K <= per, so K <= 16
    at least) the left and k loops unroll and the j loop is vector code, each
    pixel's values read once for its K choices (with 2-D indexing: offsets
    computed as k * W + j defeat it).
    """
    K = len(ks)
    W = base.shape[0]
    per = 64 // bits
    if K <= 16:  # K <= per (one word), written with the constant K: LLVM drops the other branch at once
        for j in range(1, W):
            packed = np.uint64(0)
            for left in range(K):
                packed |= np.uint64(_nearest(g, count[j], j, base[j] + g[left, j - 1], K)) << np.uint64(bits * left)
            word[j] = packed
    else:
        for j in range((K + per - 1) // per * W):
            word[j] = 0
        for left in range(K):
            w = word[(left // per) * W:(left // per + 1) * W]
            shift = np.uint64(bits * (left % per))
            for j in range(1, W):
                w[j] |= np.uint64(_nearest(g, count[j], j, base[j] + g[left, j - 1], K)) << shift


@leafjit
def scan_row(g, prev, has_prev, cur, cur_s, nxt, has_next, base, count, word, out_s, out_f, ks):
    """One row of the scan: out_s (W,) the inputs chosen, out_f (W,) their gray values.

    g : (K, W) the row's gray values; prev : the final
    row above; cur, nxt : the seed of this row and of the row below (cur_s:
    the seed's inputs). Pixel (i, j) takes the G_k(i, j) nearest the mean of
    its in-image 8-neighbours' current values: the row above final, the left
    neighbour just chosen, the right neighbour and the row below still at the
    seed. Minimising |G_k - m| is minimising the variance of the neighbours
    with G_k; the test |n G_k - S| (S the sum, n the count) avoids a division.

    The left neighbour is one of the K inputs, so each pixel's choice is
    first tabulated for every choice the left neighbour can make
    (``choices_after``, vector code, the K choices packed in one word), then
    one serial pass follows the choices from left to right, a shift and a
    mask per pixel. A pixel with no neighbour (a 1 x 1 image) keeps its seed.
    """
    K = len(ks)
    W = cur.shape[0]
    neighbour_sums(prev, has_prev, cur, nxt, has_next, base, count)
    c = cur_s[0]
    if count[0] > 0.0:  # pixel 0 has no left neighbour
        c = _nearest(g, count[0], np.int64(0), base[0], K)  # j = 0 not a literal: one _nearest to compile
    # the K choices of a pixel packed in words of 64 bits, ``per`` choices of ``bits`` bits a word
    bits = 1
    while (1 << bits) < K:
        bits += 1
    per = 64 // bits
    choices_after(base, count, g, bits, word, ks)
    out_s[0] = c
    out_f[0] = g[c, 0]
    mask = np.uint64((1 << bits) - 1)
    b = np.uint64(bits)
    w = np.uint64(W)
    cu = np.uint64(c)
    if K <= 16:  # one word a pixel, K <= per, written with the constant K (as in choices_after): a shift and a mask
        for j in range(1, W):  # the serial pass
            cu = (word[j] >> (b * cu)) & mask
            out_s[j] = cu
            out_f[j] = g[cu, j]
    else:
        pu = np.uint64(per)
        for j in range(1, W):
            cu = (word[(cu // pu) * w + np.uint64(j)] >> (b * (cu % pu))) & mask
            out_s[j] = cu
            out_f[j] = g[cu, j]


@ngjit
def scan_band(values, colours, tables, valid, negate, r0, r1, mend, source, intermediate):
    """The scan over rows r0..r1-1, writing ``source`` (H, W) int32 and ``intermediate`` (H, W, 3).

    ``intermediate`` None: nothing gathered (nor ``colours`` read, for stored gray values).
    Row r0 - 1 is taken as its seed (a guess, ``mend=False``) or as its final
    value from ``source`` (``mend=True``). With ``mend`` the rows already hold
    a result computed from the guess, and the scan stops at the first row
    that comes out as before: every later row then comes out the same too,
    since a row depends on the rows above only through the row just above
    (the rest it reads is the seed). Returns the row where it stopped, or r1.
    ``seed="min"`` (``negate`` True; None for ``"max"``) is ``seed="max"``
    on the negated gray values (sums and distances negate exactly). ``valid``
    (K, H, W) bool, or None: where valid[k, i, j] is False input k is not a
    candidate at (i, j).
    """
    K = len(colours)
    ks = colours  # K, known when compiling, for the helpers
    H, W = source.shape
    g_cur = empty((K, W), np.float64)
    g_nxt = empty((K, W), np.float64)
    prev = empty(W, np.float64)
    cur = empty(W, np.float64)
    nxt = empty(W, np.float64)
    cur_s = empty(W, np.int32)
    nxt_s = empty(W, np.int32)
    new_s = empty(W, np.int32)
    new_f = empty(W, np.float64)
    base = empty(W, np.float64)
    count = empty(W, np.float64)
    bits = 1
    while (1 << bits) < K:
        bits += 1
    word = empty((K + 64 // bits - 1) // (64 // bits) * W, np.uint64)
    rows = empty((K, 3 * W) if intermediate is not None else (K, 0), np.uint8)  # colour rows for gather_row
    if r0 > 0:
        gray_row(values, colours, tables, negate, valid, r0 - 1, g_nxt)
        if mend:
            for j in range(W):
                prev[j] = g_nxt[source[r0 - 1, j], j]
        else:
            seed_row(g_nxt, prev, nxt_s, ks)
    gray_row(values, colours, tables, negate, valid, r0, g_cur)
    seed_row(g_cur, cur, cur_s, ks)
    for i in range(r0, r1):
        has_next = i + 1 < H
        if has_next:
            gray_row(values, colours, tables, negate, valid, i + 1, g_nxt)
            seed_row(g_nxt, nxt, nxt_s, ks)
        scan_row(g_cur, prev, i > 0, cur, cur_s, nxt, has_next, base, count, word, new_s, new_f, ks)
        if mend:
            same = True
            for j in range(W):
                if new_s[j] != source[i, j]:
                    same = False
                    break
            if same:
                return i
        src = source[i]
        for j in range(W):
            src[j] = new_s[j]
        if intermediate is not None:
            gather_row(colours, i, new_s, rows, intermediate[i])
        prev, new_f = new_f, prev
        g_cur, g_nxt = g_nxt, g_cur
        cur, nxt = nxt, cur
        cur_s, nxt_s = nxt_s, cur_s
    return r1


@ngjit
def pick_rows(lo, hi, values, colours, tables, valid, negate, source, intermediate):
    """Rule ``max`` (``min``: ``negate`` True, else None) over rows lo..hi-1: the seed's input and its colour."""
    K = len(colours)
    ks = colours
    W = source.shape[1]
    g = empty((K, W), np.float64)
    f = empty(W, np.float64)
    rows = empty((K, 3 * W), np.uint8)
    for i in range(lo, hi):
        gray_row(values, colours, tables, negate, valid, i, g)
        seed_row(g, f, source[i], ks)
        gather_row(colours, i, source[i], rows, intermediate[i])


@leafjit
def gather_row(colours, i, which, rows, out):
    """out[j] = colours[which[j]][i, j] (W, 3); rows: a (K, 3 W) uint8 scratch.

    The K rows i are copied into ``rows`` first: picking from the tuple of
    inputs per pixel branches on the input, picking from the copy does not
    (two thirds of the time for three inputs).
    """
    K = len(colours)
    W = which.shape[0]
    for k in range(K):
        src = colours[k][i].reshape(3 * W)
        dst = rows[k]
        for j in range(3 * W):
            dst[j] = src[j]
    for j in range(W):
        k = which[j]
        out[j, 0] = rows[k, 3 * j]
        out[j, 1] = rows[k, 3 * j + 1]
        out[j, 2] = rows[k, 3 * j + 2]


@ngjit
def picked_gray_row(values, colour, tables, index, i, out):
    """out[j] = the gray value of input index[i, j] at (i, j) (the IF image's gray, row i).

    colour : (H, W, 3) uint8, the picked pixels' colours (the IF image), for
    8-bit inputs (``values`` None): the value is made from them by input
    index[i, j]'s tables, as ``gray_row`` makes it. Stored gray values
    (16-bit inputs) are read instead.
    """
    W = out.shape[0]
    which = index[i]
    if values is not None:
        for j in range(W):
            out[j] = values[which[j], i, j]
    else:
        rgb = colour[i]
        for j in range(W):
            k = which[j]
            out[j] = (tables[k, 0, rgb[j, 0]] + tables[k, 1, rgb[j, 1]]) + tables[k, 2, rgb[j, 2]]


@ngjit
def picked_gray_rows(lo, hi, values, colour, tables, index, out):
    """out[i] = picked_gray_row(..., i) for rows lo..hi-1."""
    for i in range(lo, hi):
        picked_gray_row(values, colour, tables, index, i, out[i])


@ngjit
def gray_rows(lo, hi, values, colours, tables, out):
    """out[:, i] = the K gray rows i, for rows lo..hi-1 (the float64 gray stack)."""
    K = out.shape[0]
    W = out.shape[2]
    row = empty((K, W), np.float64)
    for i in range(lo, hi):
        gray_row(values, colours, tables, None, None, i, row)
        for k in range(K):
            dst = out[k, i]
            for j in range(W):
                dst[j] = row[k, j]


@ngjit
def gather_rows(lo, hi, colours, index, lut, out):
    """out[i, j] = colours[lut[index[i, j]]][i, j] for rows lo..hi-1.

    ``lut`` maps index values to inputs: the identity for a source map, the
    region -> input choice for a label map.
    """
    W = out.shape[1]
    which = empty(W, np.int32)
    rows = empty((len(colours), 3 * W), np.uint8)
    for i in range(lo, hi):
        idx = index[i]
        for j in range(W):
            which[j] = lut[idx[j]]
        gather_row(colours, i, which, rows, out[i])


@ngjit
def luma_rows(lo, hi, rgb, scale, out):
    """out = (0.299 R + 0.587 G + 0.114 B) / scale (BT.601), in float64, rows lo..hi-1."""
    W = rgb.shape[1]
    for i in range(lo, hi):
        for j in range(W):
            v = 0.299 * np.float64(rgb[i, j, 0]) + 0.587 * np.float64(rgb[i, j, 1]) + 0.114 * np.float64(rgb[i, j, 2])
            out[i, j] = v / scale if scale != 1.0 else v

