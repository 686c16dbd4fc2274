"""Kernels of the quality mode: Gaussian blur, the focus decision, gathers and region keys.

Each takes ``lo, hi`` first and works on the rows ``lo..hi`` of its output, so
that ``_threads.in_parallel`` can run bands of rows on the shared pool (the
kernels release the GIL).
"""

import numpy as np

from . import empty, leafjit, least, most, ngjit


@ngjit
def reflect(i, n):
    """Index ``i`` folded into 0..n-1 as scipy.ndimage's ``mode="reflect"`` (d c b a | a b c d | d c)."""
    if n == 1:
        return 0
    period = 2 * n
    i = i % period
    return i if i < n else period - 1 - i


@ngjit
def blur_rows(lo, hi, src, rows, taps, out):
    """out[t] = row ``rows[t]`` of the 2-D separable correlation of ``src`` with ``taps``, t in lo..hi.

    src (H, W) float; rows (T,) int64; taps (2r + 1,) float32; out (T, W)
    float32. Borders: scipy's ``reflect``. Each output row is made at once:
    the column pass sums 2r + 1 source rows into a padded work row (whose
    ends hold the reflected columns), the row pass then runs along it; both
    inner loops run over the columns, so they vectorise.
    """
    H, W = src.shape
    n = taps.shape[0]
    r = (n - 1) // 2
    col = empty(W + 2 * r, np.float32)
    acc = empty(W, np.float32)
    for t in range(lo, hi):
        i = rows[t]
        c = col[r:r + W]
        c[:] = 0.0
        for q in range(n):
            w = taps[q]
            s = src[reflect(i - r + q, H)]
            for j in range(W):
                c[j] += w * s[j]
        for j in range(r):  # the reflected columns each side
            col[r - 1 - j] = col[r + reflect(-1 - j, W)]
            col[r + W + j] = col[r + reflect(W + j, W)]
        acc[:] = 0.0
        for q in range(n):
            w = taps[q]
            for j in range(W):
                acc[j] += w * col[j + q]
        o = out[t]
        for j in range(W):
            o[j] = acc[j]


@ngjit
def valid_mean(lo, hi, gray, valid, has_valid, out):
    """out = the mean over the valid inputs of each pixel (every input when not ``has_valid``); float32."""
    K, H, W = gray.shape
    for i in range(lo, hi):
        for j in range(W):
            s = 0.0
            n = 0
            for k in range(K):
                if not has_valid or valid[k, i, j]:
                    s += gray[k, i, j]
                    n += 1
            out[i, j] = s / most(n, 1)


@leafjit
def _deviation_row(gray, predicted, valid, has_valid, i, out):
    """out[k, j] = (gray[k, i, j] - predicted[i, j])^2, 0 where input k is not valid."""
    K, H, W = gray.shape
    p = predicted[i]
    for k in range(K):
        g = gray[k, i]
        o = out[k]
        for j in range(W):
            e = g[j] - p[j]
            o[j] = e * e
        if has_valid:
            v = valid[k, i]
            for j in range(W):
                if not v[j]:
                    o[j] = 0.0


@ngjit
def decide(lo, hi, gray, predicted, valid, has_valid, tau, fine, choice, composite):
    """One pass of the focus decision on rows lo..hi.

    The deviation of input k at pixel p is ``e_k(p) = (x_k(p) - P(p))^2``,
    P the blurred composite (``predicted``). ``box_k(p)`` sums e_k over p's
    in-image 3 x 3 neighbours (only where input k is valid). A pixel takes the
    valid input with the largest e_k when ``fine`` and that largest e_k
    exceeds the second largest by more than ``tau``; otherwise the valid input
    with the largest box_k. Ties: the lowest k.

    gray (K, H, W) float64; predicted (H, W) float32; valid (K, H, W) bool;
    choice (H, W) int32 and composite (H, W) float32 (the chosen input's gray
    value, the next pass's composite) are written on rows lo..hi. The
    deviations of three rows are kept in a ring, so each is computed once.
    """
    K, H, W = gray.shape
    ring = empty((3, K, W), np.float32)  # rows i - 1, i, i + 1 at slots (i - 1) % 3, i % 3, (i + 1) % 3
    box = empty((K, W + 2), np.float32)  # 3-row sums, one zero column each side
    box[:, 0] = 0.0
    box[:, W + 1] = 0.0
    if lo > 0:
        _deviation_row(gray, predicted, valid, has_valid, lo - 1, ring[(lo - 1) % 3])
    if lo < hi:
        _deviation_row(gray, predicted, valid, has_valid, lo, ring[lo % 3])
    for i in range(lo, hi):
        below = ring[(i + 1) % 3]
        if i + 1 < H:
            _deviation_row(gray, predicted, valid, has_valid, i + 1, below)
        above = ring[(i - 1) % 3]
        here = ring[i % 3]
        for k in range(K):
            b = box[k]
            a_k, h_k, w_k = above[k], here[k], below[k]
            if i > 0 and i + 1 < H:
                for j in range(W):
                    b[j + 1] = a_k[j] + h_k[j] + w_k[j]
            elif i > 0:
                for j in range(W):
                    b[j + 1] = a_k[j] + h_k[j]
            elif i + 1 < H:
                for j in range(W):
                    b[j + 1] = h_k[j] + w_k[j]
            else:
                for j in range(W):
                    b[j + 1] = h_k[j]
        for j in range(W):
            first = -1.0
            second = -1.0
            first_k = 0
            box_best = -1.0
            box_k = 0
            for k in range(K):
                if has_valid and not valid[k, i, j]:
                    continue
                e = here[k, j]
                if e > first:
                    second = first
                    first = e
                    first_k = k
                elif e > second:
                    second = e
                bsum = box[k, j] + box[k, j + 1] + box[k, j + 2]
                if bsum > box_best:
                    box_best = bsum
                    box_k = k
            pick = first_k if fine and (second < 0.0 or first - second > tau) else box_k
            choice[i, j] = pick
            composite[i, j] = gray[pick, i, j]


@ngjit
def least_deviation(lo, hi, gray, predicted, valid, has_valid, rows, out):
    """out[t, j] = min over the valid k of (x_k - P)^2 at pixel (rows[t], j); out (T, W) float32."""
    K = gray.shape[0]
    W = gray.shape[2]
    for t in range(lo, hi):
        i = rows[t]
        for j in range(W):
            low = np.inf
            for k in range(K):
                if not has_valid or valid[k, i, j]:
                    e = gray[k, i, j] - predicted[i, j]
                    low = least(low, e * e)
            out[t, j] = low


@ngjit
def gather_gray(lo, hi, gray, choice, out):
    """out[i, j] = gray[choice[i, j], i, j] on rows lo..hi (float32)."""
    W = gray.shape[2]
    for i in range(lo, hi):
        for j in range(W):
            out[i, j] = gray[choice[i, j], i, j]


@ngjit
def region_keys(lo, hi, labels, choice, K, out):
    """out = labels * K + choice on rows lo..hi (int32): one key per (watershed region, input) pair."""
    W = labels.shape[1]
    for i in range(lo, hi):
        for j in range(W):
            out[i, j] = labels[i, j] * K + choice[i, j]


@ngjit
def blur_cost(gray, rows, taps, valid, has_valid, scratch, blurred):
    """Sum and count, over pixels (rows[t], j), of min_k sum_{m != k} (x_m - G x_k)^2 (all inputs valid there).

    gray (K, H, W) float64; rows (T,) int64; taps (2r + 1,) float64;
    scratch (W,) float64 and blurred (K, W) float64 are work rows.
    Borders: scipy's ``reflect``. Returns (sum, count).
    """
    K, H, W = gray.shape
    n = taps.shape[0]
    r = (n - 1) // 2
    total = 0.0
    count = 0
    for t in range(rows.shape[0]):
        i = rows[t]
        for k in range(K):
            scratch[:] = 0.0  # the column pass of row i
            for q in range(n):
                w = taps[q]
                src = gray[k, reflect(i - r + q, H)]
                for j in range(W):
                    scratch[j] += w * src[j]
            for j in range(W):  # then the row pass
                acc = 0.0
                if j >= r and j + r < W:
                    for q in range(n):
                        acc += taps[q] * scratch[j - r + q]
                else:
                    for q in range(n):
                        acc += taps[q] * scratch[reflect(j - r + q, W)]
                blurred[k, j] = acc
        for j in range(W):
            ok = True
            if has_valid:
                for k in range(K):
                    ok = ok and valid[k, i, j]
            if not ok:
                continue
            best = np.inf
            for k in range(K):
                s = 0.0
                for m in range(K):
                    if m != k:
                        e = gray[m, i, j] - blurred[k, j]
                        s += e * e
                best = least(best, s)
            total += best
            count += 1
    return total, count
