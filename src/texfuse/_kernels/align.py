"""Kernels of the alignment stage: the image pyramid, the registration sums, the bilinear warp.

Conventions (SPEC sections 9 and 12): pixel centres at integer coordinates, x
(column) to the right, y (row) down. A 3 x 3 matrix ``m`` maps a point (x, y, 1)
of the reference frame to the point of the moving image that is sampled for
it; with ``projective`` the result is divided by its third coordinate.
A point is inside a (H, W) image when 0 <= x <= W - 1 and 0 <= y <= H - 1.
"""

import numpy as np

from . import empty, leafjit, least, most, ngjit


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


@leafjit
def smooth_at(img, y, x):
    """The 3 x 3 binomial [1 2 1]^T [1 2 1] / 16 of ``img`` at pixel (x, y), borders replicated.

    (The binomial is nearly a Gaussian of sigma 1/sqrt(2) px.)
    """
    H, W = img.shape
    ya = most(y - 1, 0)
    yc = least(y + 1, H - 1)
    xa = most(x - 1, 0)
    xc = least(x + 1, W - 1)
    top = img[ya, xa] + 2.0 * img[ya, x] + img[ya, xc]
    mid = img[y, xa] + 2.0 * img[y, x] + img[y, xc]
    bot = img[yc, xa] + 2.0 * img[yc, x] + img[yc, xc]
    return (top + 2.0 * mid + bot) * 0.0625


@ngjit
def smooth_bilinear(img, px, py):
    """Bilinear interpolation at (px, py), inside the image, of ``img`` smoothed by the 3 x 3 binomial.

    Bilinear weights (1 - f, f) over cells x0, x0 + 1 of the smoothed image are
    weights ((1 - f), (2 - f), (1 + f), f) / 4 over x0 - 1 .. x0 + 2 of the
    image itself (indices clamped: the replicated border), likewise in y; so
    the smoothed image is never made.
    """
    H, W = img.shape
    x0, _, fx = cell(px, W)
    y0, _, fy = cell(py, H)
    wx0, wx1, wx2, wx3 = (1.0 - fx) * 0.25, (2.0 - fx) * 0.25, (1.0 + fx) * 0.25, fx * 0.25
    xa, xb, xc, xd = most(x0 - 1, 0), x0, least(x0 + 1, W - 1), least(x0 + 2, W - 1)
    v = 0.0
    for j in range(4):
        if j == 0:
            yy, wy = most(y0 - 1, 0), (1.0 - fy) * 0.25
        elif j == 1:
            yy, wy = y0, (2.0 - fy) * 0.25
        elif j == 2:
            yy, wy = least(y0 + 1, H - 1), (1.0 + fy) * 0.25
        else:
            yy, wy = least(y0 + 2, H - 1), fy * 0.25
        v += wy * (((wx0 * img[yy, xa] + wx1 * img[yy, xb]) + (wx2 * img[yy, xc] + wx3 * img[yy, xd])))
    return v


@leafjit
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
    i0 = least(np.int64(p), n - 2)  # p >= 0, so truncating is floor; p = n - 1 takes the last cell with fraction 1
    if i0 < 0:
        i0 = 0
    return i0, least(i0 + 1, n - 1), p - i0


@ngjit
def template_rows(level, xs, ys, a, bx, by, model, t, sd):
    """Reference value, and steepest-descent row of the model, at every sample (xs[s], ys[s]).

    Values are those of ``level`` smoothed by the 3 x 3 binomial (``smooth_at``).
    The sample's normalised coordinates are u = a x + bx, v = a y + by; the
    gradient (central differences of the smoothed level) is taken per unit of u. The
    row is grad T . dW/dp at p = 0 for ``model`` 0 translation (tx, ty),
    1 similarity (a, b, tx, ty), 2 affine (row-major 2 x 3 minus the
    identity), 3 homography (the affine six, then the two perspective terms).
    """
    inv = 0.5 / a
    for s in range(xs.shape[0]):
        x = xs[s]
        y = ys[s]
        t[s] = smooth_at(level, y, x)
        gu = (smooth_at(level, y, x + 1) - smooth_at(level, y, x - 1)) * inv
        gv = (smooth_at(level, y + 1, x) - smooth_at(level, y - 1, x)) * inv
        u = a * x + bx
        v = a * y + by
        if model == 0:
            sd[s, 0] = gu
            sd[s, 1] = gv
        elif model == 1:
            sd[s, 0] = gu * u + gv * v
            sd[s, 1] = gv * u - gu * v
            sd[s, 2] = gu
            sd[s, 3] = gv
        else:
            sd[s, 0] = gu * u
            sd[s, 1] = gu * v
            sd[s, 2] = gu
            sd[s, 3] = gv * u
            sd[s, 4] = gv * v
            sd[s, 5] = gv
            if model == 3:
                r = gu * u + gv * v
                sd[s, 6] = -r * u
                sd[s, 7] = -r * v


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
    vec = empty(3 * n, np.float64)
    vec[:] = 0.0
    outside = empty((n, n), np.float64)
    outside[:] = 0.0
    for s in range(lo, hi):
        px, py = map_point(m, float(xs[s]), float(ys[s]), projective)
        if inside(px, py, W, H):
            v = smooth_bilinear(img, px, py)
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
            out_gray[y, x] = ((w00 * src_gray[y0, x0] + w01 * src_gray[y0, x1])
                              + (w10 * src_gray[y1, x0] + w11 * src_gray[y1, x1]))
            for ch in range(3):
                v = ((w00 * src_colour[y0, x0, ch] + w01 * src_colour[y0, x1, ch])
                     + (w10 * src_colour[y1, x0, ch] + w11 * src_colour[y1, x1, ch]))
                out_colour[y, x, ch] = np.uint8(np.rint(v))
