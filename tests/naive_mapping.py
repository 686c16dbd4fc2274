"""Slow, obviously-correct references for the mesh-side kernels (charts, matching, atlas)."""

from collections import deque

import numpy as np


def naive_planar_charts(vertices, faces, valid, chart_angle):
    """BFS over faces sharing an edge (vertices welded by exact position), in plain Python."""
    key = {}
    welded = []
    for v in map(tuple, vertices):
        welded.append(key.setdefault(v, len(key)))
    edge_faces = {}
    for f, (a, b, c) in enumerate(faces):
        if not valid[f]:
            continue
        for p, q in ((a, b), (b, c), (c, a)):
            e = tuple(sorted((welded[p], welded[q])))
            edge_faces.setdefault(e, []).append(f)
    nbrs = [set() for _ in faces]
    for fs in edge_faces.values():
        for f, g in zip(fs[:-1], fs[1:]):
            if f != g:
                nbrs[f].add(g)
                nbrs[g].add(f)
    normals = []
    for a, b, c in faces:
        n = np.cross(vertices[b] - vertices[a], vertices[c] - vertices[a])
        ln = np.linalg.norm(n)
        normals.append(n / ln if ln > 0 else n)
    cos_limit = np.cos(np.deg2rad(chart_angle)) - 1e-12
    chart = [-1] * len(faces)
    count = 0
    for seed in range(len(faces)):
        if not valid[seed] or chart[seed] >= 0:
            continue
        chart[seed] = count
        queue = deque([seed])
        while queue:
            f = queue.popleft()
            for g in sorted(nbrs[f]):
                if chart[g] < 0 and valid[g] and float(np.dot(normals[g], normals[seed])) >= cos_limit:
                    chart[g] = count
                    queue.append(g)
        count += 1
    return np.array(chart, dtype=np.int64), count


def naive_segment_features(labels):
    """Area, bbox, centroid (x right, y down, continuous), angle (v up) and elongation per region."""
    out = []
    for r in range(labels.max() + 1):
        rows, cols = np.nonzero(labels == r)
        x = cols + 0.5
        y = -(rows + 0.5)
        cov = np.cov(np.stack([x, y]), bias=True) + np.eye(2) / 12.0
        evals, evecs = np.linalg.eigh(cov)
        major = evecs[:, 1]
        angle = np.arctan2(major[1], major[0])
        if angle <= -np.pi / 2:
            angle += np.pi
        if angle > np.pi / 2:
            angle -= np.pi
        out.append({
            "area": len(rows),
            "bbox": (rows.min(), cols.min(), rows.max() + 1, cols.max() + 1),
            "centroid": (x.mean(), -y.mean()),
            "angle": angle,
            "elongation": np.sqrt(evals[1] / evals[0]),
        })
    return out


def naive_greedy(chart_area, segment_area, tol):
    """Segments, largest first, take the free chart nearest in |ln ratio| within tol (O(S C))."""
    free = np.ones(len(chart_area), dtype=bool)
    match = {}
    for s in sorted(range(len(segment_area)), key=lambda i: -segment_area[i]):
        d = np.abs(np.log(chart_area) - np.log(segment_area[s]))
        d[~free] = np.inf
        c = int(np.argmin(d))
        if d[c] <= np.log(tol) * (1 + 1e-12):
            match[s] = c
            free[c] = False
    return match


def naive_tile(fused, labels, window, segment, outside, pad, pad_from_texture=False):
    """The padded texels of one tile: clamp into the tile (unless padded from the texture), then into
    the image."""
    r0, c0, h, w = window
    ii, jj = np.arange(-pad, h + pad), np.arange(-pad, w + pad)
    if not pad_from_texture:
        ii, jj = np.clip(ii, 0, h - 1), np.clip(jj, 0, w - 1)
    ii, jj = ii + r0, jj + c0
    inside = ((ii >= 0) & (ii < fused.shape[0]))[:, None] & ((jj >= 0) & (jj < fused.shape[1]))[None, :]
    ci = np.clip(ii, 0, fused.shape[0] - 1)
    cj = np.clip(jj, 0, fused.shape[1] - 1)
    tile = fused[ci][:, cj].copy()
    if outside is not None and segment >= 0:
        mask = inside & (labels[ci][:, cj] == segment)
        tile[~mask] = outside
    return tile


def naive_box_uvs(vertices, faces, h, w):
    """Box projection face by face: along the main axis of the face's normal, the mesh's
    bounding box fitted into an h x w texture; (u, v) axes chosen so front faces stay
    counter-clockwise."""
    corners = vertices[faces]
    lo = corners.reshape(-1, 3).min(axis=0)
    scale = min(h, w) / np.max(corners.reshape(-1, 3).max(axis=0) - lo)
    axes = {(0, True): (1, 2), (0, False): (2, 1), (1, True): (2, 0), (1, False): (0, 2),
            (2, True): (0, 1), (2, False): (1, 0)}
    uvs = np.zeros((len(faces), 3, 2))
    for f, tri in enumerate(corners):
        n = np.cross(tri[1] - tri[0], tri[2] - tri[0])
        main = int(np.argmax(np.abs(n)))
        a, b = axes[(main, bool(n[main] >= 0))]
        for k in range(3):
            uvs[f, k] = ((tri[k, a] - lo[a]) * scale / w, (tri[k, b] - lo[b]) * scale / h)
    return uvs


def naive_chart_borders(vertices, faces, face_chart):
    """{(face, corner, other)}: face's edge corner -> corner + 1 shared (vertices welded by exact
    position) by another chart's face; on an edge of three or more faces, every other chart's face."""
    key = {}
    welded = [key.setdefault(tuple(v), len(key)) for v in vertices]
    edges = {}
    for f, tri in enumerate(faces):
        if face_chart[f] < 0:
            continue
        for k in range(3):
            e = frozenset((welded[tri[k]], welded[tri[(k + 1) % 3]]))
            edges.setdefault(e, []).append((f, k))
    out = set()
    for members in edges.values():
        for f, k in members:
            for g, _ in members:
                if face_chart[g] != face_chart[f]:
                    out.add((f, k, g))
    return out
