"""Kernels of stage 5 (mesh charts): region growing over edge-adjacent faces."""

import numpy as np

from . import ngjit


@ngjit
def grow_planar_charts(nbr_ptr, nbr_idx, normals, valid, cos_limit, face_chart, queue):
    """Grow planar charts by breadth-first search; return the chart count.

    Charts are seeded in face order. A face joins the chart of a neighbour
    when it is valid, still unassigned, and its unit normal is within the
    angle of the chart's seed normal (``dot >= cos_limit``).

    Parameters
    ----------
    nbr_ptr : (F + 1,) int64
        CSR row pointers of the face adjacency.
    nbr_idx : (E,) int64
        CSR neighbour face indices.
    normals : (F, 3) float64
        Unit face normals.
    valid : (F,) bool
        Faces that may belong to a chart.
    cos_limit : float
        Cosine of ``chart_angle``.
    face_chart : (F,) int64
        Output, filled with -1 by the caller; chart of each face.
    queue : (F,) int64
        Work space.
    """
    n_faces = face_chart.shape[0]
    n_charts = 0
    for seed in range(n_faces):
        if not valid[seed] or face_chart[seed] >= 0:
            continue
        sx = normals[seed, 0]
        sy = normals[seed, 1]
        sz = normals[seed, 2]
        face_chart[seed] = n_charts
        head = 0
        tail = 0
        queue[tail] = seed
        tail += 1
        while head < tail:
            f = queue[head]
            head += 1
            for k in range(nbr_ptr[f], nbr_ptr[f + 1]):
                g = nbr_idx[k]
                if face_chart[g] >= 0 or not valid[g]:
                    continue
                if normals[g, 0] * sx + normals[g, 1] * sy + normals[g, 2] * sz >= cos_limit:
                    face_chart[g] = n_charts
                    queue[tail] = g
                    tail += 1
        n_charts += 1
    return n_charts
