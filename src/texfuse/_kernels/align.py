"""Kernels of the alignment stage: the image pyramid, the registration sums, the bilinear warp.

Conventions (SPEC sections 9 and 12): pixel centres at integer coordinates, x
(column) to the right, y (row) down. A 3 x 3 matrix ``m`` maps a point (x, y, 1)
of the reference frame to the point of the moving image that is sampled for
it; with ``projective`` the result is divided by its third coordinate.
A point is inside a (H, W) image when 0 <= x <= W - 1 and 0 <= y <= H - 1.
"""

import numpy as np

from . import ngjit


@ngjit
def downsample_rows(lo, hi, src, dst):
    """Rows lo..hi-1 of ``dst``: the mean of each 2 x 2 block of ``src``.

    dst[i, j] = mean of src[2i:2i+2, 2j:2j+2], so dst pixel (j, i) is centred on
    src point (2j + 1/2, 2i + 1/2); an odd last row or column of src is dropped.
    """
    W = dst.shape[1]
    for i in range(lo, hi):
        r0 = 2 * i
        for j in range(W):
            c0 = 2 * j
            dst[i, j] = 0.25 * ((src[r0, c0] + src[r0, c0 + 1]) + (src[r0 + 1, c0] + src[r0 + 1, c0 + 1]))


@ngjit
def smooth_rows(lo, hi, src, dst):
    """Rows lo..hi-1 of ``dst``: src filtered by the 3 x 3 binomial [1 2 1]^T [1 2 1] / 16.

    Borders are replicated. (The binomial is a Gaussian of sigma 1/sqrt(2) px, nearly.)
    """
    H, W = src.shape
    for i in range(lo, hi):
        ra = max(i - 1, 0)
        rc = min(i + 1, H - 1)
        for j in range(W):
            ja = max(j - 1, 0)
            jc = min(j + 1, W - 1)
            top = src[ra, ja] + 2.0 * src[ra, j] + src[ra, jc]
            mid = src[i, ja] + 2.0 * src[i, j] + src[i, jc]
            bot = src[rc, ja] + 2.0 * src[rc, j] + src[rc, jc]
            dst[i, j] = (top + 2.0 * mid + bot) * 0.0625


@ngjit
def map_point(m, x, y, projective):
    """(m @ (x, y, 1)), divided by its third coordinate when ``projective``.

    A point that maps to or behind the line at infinity (w <= 0) comes back as
    (-1, -1), which is outside every image.
    """
    px = m[0, 0] * x + m[0, 1] * y + m[0, 2]
    py = m[1, 0] * x + m[1, 1] * y + m[1, 2]
    if projective:
        w = m[2, 0] * x + m[2, 1] * y + m[2, 2]
        if not w > 0.0:
            return -1.0, -1.0
        px /= w
        py /= w
    return px, py


@ngjit
def inside(px, py, W, H):
    """True when the point lies in [0, W-1] x [0, H-1] (False for NaN)."""
    return px >= 0.0 and px <= W - 1.0 and py >= 0.0 and py <= H - 1.0


@ngjit
def cell(p, n):
    """Bilinear cell of coordinate p in 0..n-1: (i0, i1, fraction), i1 = i0 + 1 except at n = 1."""
    i0 = min(int(p), n - 2)  # p >= 0, so int() is floor; p = n - 1 takes the last cell with fraction 1
    if i0 < 0:
        i0 = 0
    return i0, min(i0 + 1, n - 1), p - i0


@ngjit
def ic_sums(lo, hi, xs, ys, tv, sd, m, projective, img, out):
    """The sums one inverse-compositional iteration needs, over samples lo..hi-1.

    Sample s is the reference pixel (xs[s], ys[s]) with reference value tv[s]
    and steepest-descent row sd[s] (n values). The moving image ``img`` is
    sampled (bilinear) at m (x, y, 1). ``out`` (6 + 3 n + n n,) receives, over
    the samples whose point is inside ``img``: their count, sum I, sum I^2,
    sum T, sum T^2, sum T I, then sum sd I, sum sd T, sum sd (n each); then,
    over the samples whose point is outside, sum sd sd^T (n x n, row-major).
    """
    H, W = img.shape
    n = sd.shape[1]
    out[:] = 0.0
    c = 0.0
    si = 0.0
    sii = 0.0
    st = 0.0
    stt = 0.0
    sti = 0.0
    vec = np.zeros(3 * n)
    outside = np.zeros((n, n))
    for s in range(lo, hi):
        px, py = map_point(m, xs[s], ys[s], projective)
        if inside(px, py, W, H):
            x0, x1, fx = cell(px, W)
            y0, y1, fy = cell(py, H)
            top = img[y0, x0] + fx * (img[y0, x1] - img[y0, x0])
            bot = img[y1, x0] + fx * (img[y1, x1] - img[y1, x0])
            v = top + fy * (bot - top)
            t = tv[s]
            c += 1.0
            si += v
            sii += v * v
            st += t
            stt += t * t
            sti += t * v
            for a in range(n):
                d = sd[s, a]
                vec[a] += d * v
                vec[n + a] += d * t
                vec[2 * n + a] += d
        else:
            for a in range(n):
                for b in range(n):
                    outside[a, b] += sd[s, a] * sd[s, b]
    out[0] = c
    out[1] = si
    out[2] = sii
    out[3] = st
    out[4] = stt
    out[5] = sti
    for a in range(3 * n):
        out[6 + a] = vec[a]
    for a in range(n):
        for b in range(n):
            out[6 + 3 * n + a * n + b] = outside[a, b]


@ngjit
def warp_rows(lo, hi, src_gray, src_colour, m, projective, fill_gray, fill_colour,
              out_gray, out_colour, valid):
    """Rows lo..hi-1 of one input resampled (bilinear) into the reference frame.

    out[y, x] = src sampled at m (x, y, 1) where that point is inside src;
    elsewhere valid[y, x] = False and out takes the fill (the reference's
    value). Colour is interpolated in float and rounded half to even
    (``numpy.rint``); a convex combination of 0..255 stays in 0..255.
    """
    H, W = src_gray.shape
    Wo = out_gray.shape[1]
    for y in range(lo, hi):
        for x in range(Wo):
            px, py = map_point(m, float(x), float(y), projective)
            if not inside(px, py, W, H):
                valid[y, x] = False
                out_gray[y, x] = fill_gray[y, x]
                for ch in range(3):
                    out_colour[y, x, ch] = fill_colour[y, x, ch]
                continue
            valid[y, x] = True
            x0, x1, fx = cell(px, W)
            y0, y1, fy = cell(py, H)
            w00 = (1.0 - fx) * (1.0 - fy)
            w01 = fx * (1.0 - fy)
            w10 = (1.0 - fx) * fy
            w11 = fx * fy
            out_gray[y, x] = (w00 * src_gray[y0, x0] + w01 * src_gray[y0, x1]) + (w10 * src_gray[y1, x0] + w11 * src_gray[y1, x1])
            for ch in range(3):
                v = ((w00 * src_colour[y0, x0, ch] + w01 * src_colour[y0, x1, ch])
                     + (w10 * src_colour[y1, x0, ch] + w11 * src_colour[y1, x1, ch]))
                out_colour[y, x, ch] = np.uint8(np.rint(v))
