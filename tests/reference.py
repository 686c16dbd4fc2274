"""Slow, obviously-correct references for the image-side kernels (pure Python / NumPy)."""

from fractions import Fraction

import numpy as np
from scipy import ndimage as ndi


def scan_fuse(gray, seed="max"):
    """Stage 1 ``scan`` by the letter of SPEC: exact variances with Fractions, pixel by pixel."""
    K, H, W = gray.shape
    G = [[[Fraction(float(gray[k, i, j])) for j in range(W)] for i in range(H)] for k in range(K)]
    F = [[None] * W for _ in range(H)]
    S = np.zeros((H, W), dtype=int)
    for i in range(H):
        for j in range(W):
            vals = [G[k][i][j] for k in range(K)]
            best = max(vals) if seed == "max" else min(vals)
            F[i][j] = best
            S[i, j] = vals.index(best)
    for i in range(H):
        for j in range(W):
            neigh = [F[i + di][j + dj] for di in (-1, 0, 1) for dj in (-1, 0, 1)
                     if (di or dj) and 0 <= i + di < H and 0 <= j + dj < W]
            if not neigh:
                continue
            candidates = []
            for k in range(K):
                xs = neigh + [G[k][i][j]]
                m = sum(xs) / len(xs)
                var = sum((x - m) ** 2 for x in xs) / len(xs)
                # least variance; then the seed rule on the value; then lowest k
                key = (var, -G[k][i][j] if seed == "max" else G[k][i][j], k)
                candidates.append(key)
            var, _, k = min(candidates)
            F[i][j] = G[k][i][j]
            S[i, j] = k
    return np.array([[float(v) for v in row] for row in F]), S


def mean3x3(img):
    """3 x 3 mean with replicated borders: the 9 values summed in row-major order, / 9."""
    p = np.pad(np.asarray(img, dtype=np.float64), 1, mode="edge")
    H, W = img.shape
    s = np.zeros((H, W))
    for di in range(3):
        for dj in range(3):
            s = s + p[di:di + H, dj:dj + W]
    return s / 9.0


def dams(q, threshold=2):
    """Pixels with more than ``threshold`` lower 8-neighbours, Q replicated outside."""
    H, W = q.shape
    out = np.zeros((H, W), dtype=bool)
    for i in range(H):
        for j in range(W):
            n = 0
            for di in (-1, 0, 1):
                for dj in (-1, 0, 1):
                    if di or dj:
                        ii = min(max(i + di, 0), H - 1)
                        jj = min(max(j + dj, 0), W - 1)
                        n += q[ii, jj] < q[i, j]
            out[i, j] = n > threshold
    return out


def segment(gray, smooth_passes=2, levels=20, arrow_threshold=2, dam_width=1, min_region=None):
    """SPEC stage 2 with scipy's building blocks (uniform filter aside) and np.unique renumbering."""
    H, W = gray.shape
    if min_region is None:
        min_region = max(16, H * W // 10000)
    p = np.asarray(gray, dtype=np.float64)
    for _ in range(smooth_passes):
        p = mean3x3(p)
    q = np.floor(levels * p / 255 + 1e-9).astype(int)
    d = dams(q, arrow_threshold)
    if dam_width:
        d = ndi.binary_dilation(d, structure=np.ones((3, 3), bool), iterations=dam_width)
    raw, n = ndi.label(~d)
    return fill(raw, n, min_region), d


def fill(raw, n, min_region):
    """Stage 2 step 6: fill dams (0) and small regions from the nearest kept pixel, renumber."""
    sizes = np.bincount(raw.ravel(), minlength=n + 1)
    sizes[0] = 0
    keep = sizes >= max(min_region, 1)
    if not keep.any():
        if n == 0:
            return np.zeros(raw.shape, np.int32)
        keep[np.argmax(sizes)] = True
    mask = ~keep[raw]
    if mask.any():
        r, c = ndi.distance_transform_edt(mask, return_distances=False, return_indices=True)
        raw = raw[r, c]
    _, first = np.unique(raw.ravel(), return_index=True)
    old_in_order = raw.ravel()[np.sort(first)]
    lut = np.zeros(raw.max() + 1, dtype=np.int32)
    lut[old_in_order] = np.arange(len(old_in_order))
    return lut[raw]


def glcm_region(gray_u8, mask, levels=256, distances=(1,), angles=(0.0,)):
    """scikit-image's contrast and entropy of one region alone (the extra-level trick)."""
    from skimage.feature import graycomatrix, graycoprops

    g = (gray_u8.astype(np.int64) * levels) // 256
    x = np.where(mask, g, levels).astype(np.uint16)
    P = graycomatrix(x, distances, angles, levels=levels + 1, symmetric=False, normed=False)
    P = P[:levels, :levels].astype(np.float64)
    sums = P.sum(axis=(0, 1), keepdims=True)
    P = np.divide(P, sums, out=np.zeros_like(P), where=sums > 0)
    return graycoprops(P, "contrast").mean(), graycoprops(P, "entropy").mean()
