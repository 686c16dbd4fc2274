"""Kernels of stage 2: arrows and dams, label renumbering."""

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
def region_stats(labels, n, area, bbox, moments):
    """Per-region area, bounding box (r0, c0, r1, c1; exclusive ends), and raw moments.

    moments[r] = (sum row, sum col, sum row^2, sum col^2, sum row*col), pixel centres.
    """
    H, W = labels.shape
    for r in range(n):
        area[r] = 0
        bbox[r, 0] = H
        bbox[r, 1] = W
        bbox[r, 2] = 0
        bbox[r, 3] = 0
        for m in range(5):
            moments[r, m] = 0.0
    for i in range(H):
        for j in range(W):
            r = labels[i, j]
            area[r] += 1
            if i < bbox[r, 0]:
                bbox[r, 0] = i
            if j < bbox[r, 1]:
                bbox[r, 1] = j
            if i + 1 > bbox[r, 2]:
                bbox[r, 2] = i + 1
            if j + 1 > bbox[r, 3]:
                bbox[r, 3] = j + 1
            moments[r, 0] += i
            moments[r, 1] += j
            moments[r, 2] += i * i
            moments[r, 3] += j * j
            moments[r, 4] += i * j
