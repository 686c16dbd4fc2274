"""Slow, obviously-correct references for stage 1 with a validity mask (pure Python, exact Fractions).

Where ``valid[k, i, j]`` is False, input k is not a candidate at (i, j): not
for the seed, not in the scan. Input 0 is always a candidate.
"""

from fractions import Fraction

import numpy as np


def _candidates(valid, i, j, K):
    return [k for k in range(K) if k == 0 or valid[k, i, j]]


def scan_fuse_masked(gray, valid, seed="max"):
    """SPEC stage 1 ``scan`` by the letter, each pixel choosing among its valid inputs only."""
    K, H, W = gray.shape
    G = [[[Fraction(float(gray[k, i, j])) for j in range(W)] for i in range(H)] for k in range(K)]
    F = [[None] * W for _ in range(H)]
    S = np.zeros((H, W), dtype=int)
    for i in range(H):
        for j in range(W):
            ks = _candidates(valid, i, j, K)
            vals = [G[k][i][j] for k in ks]
            best = max(vals) if seed == "max" else min(vals)
            F[i][j] = best
            S[i, j] = ks[vals.index(best)]  # the lowest valid k holding the seed value
    for i in range(H):
        for j in range(W):
            neigh = [F[i + di][j + dj] for di in (-1, 0, 1) for dj in (-1, 0, 1)
                     if (di or dj) and 0 <= i + di < H and 0 <= j + dj < W]
            if not neigh:
                continue
            keys = []
            for k in _candidates(valid, i, j, K):
                xs = neigh + [G[k][i][j]]
                m = sum(xs) / len(xs)
                var = sum((x - m) ** 2 for x in xs) / len(xs)
                keys.append((var, -G[k][i][j] if seed == "max" else G[k][i][j], k))
            _, _, k = min(keys)
            F[i][j] = G[k][i][j]
            S[i, j] = k
    return np.array([[float(v) for v in row] for row in F]), S


def pick_masked(gray, valid, rule="max"):
    """Rule ``max`` / ``min`` over the valid inputs of each pixel (ties: the lowest k)."""
    K, H, W = gray.shape
    S = np.zeros((H, W), dtype=int)
    for i in range(H):
        for j in range(W):
            ks = _candidates(valid, i, j, K)
            vals = [gray[k, i, j] for k in ks]
            best = max(vals) if rule == "max" else min(vals)
            S[i, j] = ks[vals.index(best)]
    return S


def mean_masked(colour, valid):
    """Rule ``mean``: the mean colour of the valid inputs of each pixel, rounded half to even."""
    K, H, W, _ = colour.shape
    out = np.zeros((H, W, 3), dtype=np.uint8)
    for i in range(H):
        for j in range(W):
            ks = _candidates(valid, i, j, K)
            for c in range(3):
                out[i, j, c] = round(Fraction(sum(int(colour[k, i, j, c]) for k in ks), len(ks)))
    return out
