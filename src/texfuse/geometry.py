"""Mesh geometry in one place: welding, face geometry and equal-row grouping.

Charts (stage 5), the rasteriser (stage 7) and the exporters all weld
vertices, compute face normals and group equal rows; they do it through the
functions here, so each is written once.
"""

from __future__ import annotations

import numpy as np


def weld(vertices: np.ndarray) -> tuple[np.ndarray, int]:
    """Group vertices at exactly the same position (``-0.0`` and ``0.0`` are one position).

    Parameters
    ----------
    vertices : (V, 3) float64

    Returns
    -------
    group : (V,) int64
        Group id of each vertex, 0..G-1 in order of first appearance. NaN
        vertices weld only with bit-identical NaNs.
    count : int
        G, the number of distinct positions.
    """
    from ._kernels.geometry import weld_kernel

    v = np.ascontiguousarray(vertices, dtype=np.float64)
    bits = (v + 0.0).view(np.int64)  # + 0.0 turns -0.0 into 0.0
    group = np.empty(len(v), np.int64)
    count = weld_kernel(bits, group)
    return group, int(count)


def group_rows(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Groups of equal rows of ``rows (N, k)``, numbered in lexicographic order of the rows.

    Returns
    -------
    inverse : (N,) int64
        The group of every row.
    first : (G,) int64
        The first row (in order) of every group; ``rows[first]`` are the
        distinct rows, sorted.
    """
    rows = np.asarray(rows)
    n = rows.shape[0]
    if n == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    order = np.lexsort(rows.T[::-1])  # stable: equal rows keep their order
    s = rows[order]
    new = np.ones(n, dtype=bool)
    new[1:] = np.any(s[1:] != s[:-1], axis=1)
    inverse = np.empty(n, dtype=np.int64)
    inverse[order] = np.cumsum(new) - 1
    return inverse, order[new].astype(np.int64)


def face_geometry(vertices: np.ndarray, faces: np.ndarray):
    """Corners, doubled-area vectors, areas and a skip mask of every face.

    Parameters
    ----------
    vertices : (V, 3) float64
    faces : (F, 3) int64

    Returns
    -------
    corners : (F, 3, 3) float64
        Vertex positions of each face's corners.
    cross : (F, 3) float64
        (b - a) x (c - a): normal times twice the area (right-hand rule).
    area : (F,) float64
    non_finite, zero_area : (F,) bool
        A corner is NaN or infinite; the face has no area (its cross product
        is below 1e-12 of its longest edge squared, or exactly zero).
    """
    corners = vertices[faces]
    with np.errstate(invalid="ignore", over="ignore"):
        non_finite = ~np.all(np.isfinite(corners), axis=(1, 2))
        cross = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
        cross[non_finite] = 0.0
        twice = np.linalg.norm(cross, axis=1)
        edges = corners - np.roll(corners, 1, axis=1)
        longest2 = np.max(np.einsum("fij,fij->fi", edges, edges), axis=1)
        longest2[non_finite] = 0.0
    zero_area = ~non_finite & ((twice == 0.0) | (twice <= 1e-12 * longest2))
    return corners, cross, 0.5 * twice, non_finite, zero_area
