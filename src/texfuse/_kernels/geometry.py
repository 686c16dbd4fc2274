"""Numba kernels of mesh geometry (``texfuse.geometry``)."""

import numpy as np

from . import ngjit


@ngjit
def weld_kernel(bits, group):
    """Group vertices with bit-identical positions (an open-addressing hash).

    Parameters
    ----------
    bits : (V, 3) int64
        The float64 positions (with -0.0 made 0.0) viewed as integers.
    group : (V,) int64, output
        Group id of each vertex, 0..G-1 in order of first appearance.

    Returns
    -------
    int
        G, the number of distinct positions.
    """
    n = bits.shape[0]
    size = 16  # power of two; int64 products wrap, which is fine for a hash
    while size < 2 * n:
        size *= 2
    table = np.full(size, -1, np.int64)  # slot -> first vertex with that position
    count = 0
    for i in range(n):
        h = (bits[i, 0] * 0x1E3779B97F4A7C15) ^ (bits[i, 1] * 0x42B2AE3D27D4EB4F) ^ (bits[i, 2] * 0x165667B19E3779F9)
        slot = (h ^ (h >> 29)) & (size - 1)
        while True:
            k = table[slot]
            if k < 0:
                table[slot] = i
                group[i] = count
                count += 1
                break
            if bits[k, 0] == bits[i, 0] and bits[k, 1] == bits[i, 1] and bits[k, 2] == bits[i, 2]:
                group[i] = group[k]
                break
            slot = (slot + 1) & (size - 1)
    return count
