"""raster_bands draws front faces first and skips hidden back faces: its ids must be those of drawing in order."""

import numpy as np
import pytest

from texfuse._kernels.raster import EDGE_STEP, SUBPIXEL, raster_bands


def in_order(sxy, inv_w, width, height, inv_far):
    """The z-buffer of drawing the triangles one after the other (edge functions, top-left rule), in NumPy."""
    ids = np.full((height, width), -1, np.int32)
    zbuf = np.full((height, width), -1.0)
    px, py = np.meshgrid(np.arange(width) + 0.5, np.arange(height) + 0.5)
    for t in range(len(sxy)):
        (ax, ay), (bx, by), (cx, cy) = sxy[t]
        wa, wb, wc = inv_w[t]
        area2 = (cx - ax) * (by - ay) - (cy - ay) * (bx - ax)
        if area2 < 0.0:
            bx, by, wb, cx, cy, wc = cx, cy, wc, bx, by, wb
            area2 = -area2
        if area2 == 0.0:
            continue
        edges = []
        for (sx, sy), (ex, ey) in (((bx, by), (cx, cy)), ((cx, cy), (ax, ay)), ((ax, ay), (bx, by))):
            bias = 0.0 if (ey - sy) > 0.0 or ((ey - sy) == 0.0 and (ex - sx) < 0.0) else EDGE_STEP
            edges.append(((px - sx) * (ey - sy) - (py - sy) * (ex - sx), bias))
        inside = np.logical_and.reduce([e >= bias for e, bias in edges])
        z = (edges[0][0] * wa + edges[1][0] * wb + edges[2][0] * wc) * (1.0 / area2)
        win = inside & (z > zbuf) & (z >= inv_far)
        zbuf[win], ids[win] = z[win], t
    return ids


def bands_of(sxy, width, height, band_h):
    """Bounding boxes and the triangles of every band, in order (as setup and binning make them)."""
    lo, hi = sxy.min(axis=1), sxy.max(axis=1)
    bbox = np.stack([np.ceil(lo[:, 0] - 0.5), np.floor(hi[:, 0] - 0.5),
                     np.ceil(lo[:, 1] - 0.5), np.floor(hi[:, 1] - 0.5)], axis=1)
    bbox = np.clip(bbox, 0, [width - 1, width - 1, height - 1, height - 1]).astype(np.int32)
    n_bands = -(-height // band_h)
    lists = [[] for _ in range(n_bands)]
    for t, (j0, j1, i0, i1) in enumerate(bbox):
        if j0 <= j1 and i0 <= i1:
            for b in range(i0 // band_h, i1 // band_h + 1):
                lists[b].append(t)
    starts = np.zeros(n_bands + 1, np.int64)
    starts[1:] = np.cumsum([len(x) for x in lists])
    return bbox, starts, np.array([t for x in lists for t in x], np.int64)


@pytest.mark.parametrize("seed", range(6))
def test_front_faces_first_and_skipped_back_faces_give_the_in_order_image(seed):
    rng = np.random.default_rng(seed)
    width, height, band_h, n = 48, 40, 16, 120
    # triangles of all sizes and both windings, in front of and behind each other
    centre = rng.uniform([-4, -4], [width + 4, height + 4], (n, 1, 2))
    sxy = np.round((centre + rng.normal(0, rng.choice([1.5, 4, 12], (n, 1, 1)), (n, 3, 2))) * SUBPIXEL) / SUBPIXEL
    inv_w = rng.choice([0.25, 0.5, 1.0], (n, 1)) * rng.uniform(0.9, 1.1, (n, 3))
    # copies of others, before or after them: at the same depth (ties: the earlier wins, also between a front
    # and a back face), and turned round a little nearer (a back face just in front of a front face)
    for k, (src, dst) in enumerate(rng.choice(n, (30, 2), replace=False)):
        kind = k % 3
        if kind == 1:  # 1 / w the same at every corner: the same depth at every pixel, whatever the winding
            inv_w[src] = 0.75
        sxy[dst] = sxy[src] if kind == 0 else sxy[src][::-1]
        inv_w[dst] = inv_w[src] if kind == 0 else inv_w[src][::-1] * (1.0 if kind == 1 else 1.001)
    # a front face over the whole image at 1 / w = 0.5 hides what is behind it (the back faces are skipped
    # there), and back faces just in front of it, which must not be
    sxy[0], inv_w[0] = [[-100, -100], [-100, 300], [300, -100]], 0.5
    for k in rng.choice(np.arange(1, n), 10, replace=False):
        inv_w[k] = 0.5 * (1 + 1e-6)
        (ax, ay), (bx, by), (cx, cy) = sxy[k]
        if (cx - ax) * (by - ay) - (cy - ay) * (bx - ax) > 0:  # counter-clockwise on screen: turn it round
            sxy[k] = sxy[k][::-1]
    inv_far = 0.2
    bbox, starts, items = bands_of(sxy, width, height, band_h)
    ids = np.empty((height, width), np.int32)
    raster_bands(0, len(starts) - 1, sxy, inv_w, bbox, starts, items, band_h, inv_far, ids)
    expected = in_order(sxy, inv_w, width, height, inv_far)
    assert (expected >= 0).any()
    np.testing.assert_array_equal(ids, expected)


def test_a_closed_mesh_skips_its_hidden_back_faces_and_draws_the_same():
    """A sphere's back faces lie behind its front: drawn or skipped, the ids are those of drawing in order."""
    import naive_raster as nr

    from texfuse import Camera
    from texfuse.raster import prepare, rasterise

    mesh = nr.icosphere(3, np.full((4, 4, 3), 128, np.uint8))
    scene = prepare(mesh, Camera((0.3, 0.2, 3.0), (0, 0, 0)))
    vis = rasterise(scene.vertices, scene.faces, scene.face_ok, scene.camera, 64, 64)
    front = vis.ids[vis.ids >= 0]
    assert front.size > 1000
    # every pixel shows a face turned to the camera
    v = scene.vertices[scene.faces[front]]
    normal = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    assert (np.einsum("ij,ij->i", normal, np.array([0.3, 0.2, 3.0]) - v.mean(axis=1)) > 0).all()
