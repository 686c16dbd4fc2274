"""Numba kernels of the CPU rasteriser (stage 7, ``texfuse.raster``).

Deferred design: ``raster_bands`` writes, per pixel, the id of the nearest
triangle (z-buffer on interpolated 1 / w); ``shade_rows`` then evaluates that
triangle's interpolation planes at the pixel centre (perspective-correct
barycentric weights), interpolates UV, normal and position, samples the
texture and lights the pixel.

The ``*_range`` / ``raster_bands`` / ``shade_rows`` kernels work on a range of
vertices, faces, bands or rows and release the GIL, so ``texfuse.raster`` runs
them on a thread pool with dynamic load balancing (faster to compile than
``prange`` kernels with this many arguments, and robust to a busy machine).

Screen space: x = column, y = row (down), pixel (i, j) centre at (j + 0.5, i + 0.5).
Vertex positions are snapped to 1/256 pixel, so edge functions are exact in
float64 and the top-left fill rule draws a shared edge once.
"""

import numpy as np

from . import empty, inlined, leafjit, least, llvm_inlined, most, ngjit

# The helpers of ``shade_rows`` cost nothing: the kernel's machine code is that of the loop with their
# code written out (the light sum: up to register allocation). Plain njit helpers are not: LLVM's cost
# model keeps the texture sampling a call (7 % slower). ``sample_texture`` and ``surface_normal`` are
# ``inlined`` and must call no helper (that call would stay, 25 % slower); ``light_sum`` is
# ``llvm_inlined`` (numba's inlining of a third helper changes the kernel's block order, 1-3 % slower).

#: sub-pixel precision of the snapped vertex positions (8 bits, as GL rasterisers)
SUBPIXEL = 256.0
#: the smallest positive edge-function value: (p - a) is on the 1/256 grid, so is (b - a): 2^-16
EDGE_STEP = 2.0 ** -16
#: side in pixels of the tiles whose nearest depth lets ``raster_bands`` skip hidden back faces
ZTILE = 8
#: relative bound of the rounding of an interpolated 1 / w above its corners' largest (a few ulps, generously)
Z_SLACK = 1e-12
#: 1 / 255: texel bytes to 0..1
INV255 = 1.0 / 255.0


@leafjit
def _plane_distance(x, y, w, plane, near, gx, gy):
    """Signed distance of the clip-space point (x, y, ., w) to clip plane ``plane``; >= 0 inside.

    Planes: 0 near (w >= near), 1-2 guard band in x (|x| <= gx w), 3-4 in y (|y| <= gy w).
    """
    if plane == 0:
        return w - near
    if plane == 1:
        return gx * w - x
    if plane == 2:
        return gx * w + x
    if plane == 3:
        return gy * w - y
    return gy * w + y


@leafjit
def screen_point(x, y, w, width, height):
    """Pixel position (x column, y row down) of the clip-space point (x, y, ., w), w > 0, and its position
    snapped to the sub-pixel grid: ``fx, fy, sx, sy``."""
    fx = (x / w + 1.0) * 0.5 * width
    fy = (1.0 - y / w) * 0.5 * height
    return fx, fy, np.rint(fx * SUBPIXEL) / SUBPIXEL, np.rint(fy * SUBPIXEL) / SUBPIXEL


@ngjit
def project_range(lo, hi, vertices, mvp, near, gx, gy, width, height, clip_v, outcode, screen):
    """Clip-space positions of vertices lo..hi-1, their clip-plane outcodes and their screen positions.

    Parameters
    ----------
    lo, hi : int
    vertices : (V, 3) float64
    mvp : (4, 4) float64
        World -> clip (projection x view).
    near, gx, gy : float
        The near plane and the guard band (see ``_plane_distance``).
    width, height : int
        Image size in pixels.
    clip_v : (V, 4) float64, output
        Clip w is the distance along the view axis.
    outcode : (V,) int64, output
        Bit p set when the vertex is outside plane p.
    screen : (V, 5) float64, output
        ``screen_point`` and 1 / w of the vertices in front of the camera
        (w > 0), NaN for the others.
    """
    for i in range(lo, hi):
        for r in range(4):
            clip_v[i, r] = (mvp[r, 0] * vertices[i, 0] + mvp[r, 1] * vertices[i, 1]
                            + mvp[r, 2] * vertices[i, 2] + mvp[r, 3])
        code = 0
        for plane in range(5):
            if not _plane_distance(clip_v[i, 0], clip_v[i, 1], clip_v[i, 3], plane, near, gx, gy) >= 0.0:
                code |= 1 << plane
        outcode[i] = code
        w = clip_v[i, 3]
        if w > 0.0:
            fx, fy, sx, sy = screen_point(clip_v[i, 0], clip_v[i, 1], w, width, height)
            screen[i, 0], screen[i, 1], screen[i, 2], screen[i, 3], screen[i, 4] = fx, fy, sx, sy, 1.0 / w
        else:
            for c in range(5):
                screen[i, c] = np.nan


@ngjit
def classify_range(lo, hi, faces, face_ok, outcode, state):
    """Where faces lo..hi-1 stand to the clip planes.

    Parameters
    ----------
    lo, hi : int
    faces : (F, 3) int64
    face_ok : (F,) bool
    outcode : (V,) int64
        From ``project_range``.
    state : (F,) int8, output
        0: wholly inside every plane, 1: to be clipped, 2: not drawn (wholly
        outside one plane, or not ``face_ok``).
    """
    for f in range(lo, hi):
        a, b, c = outcode[faces[f, 0]], outcode[faces[f, 1]], outcode[faces[f, 2]]
        if not face_ok[f] or (a & b & c) != 0:
            state[f] = 2
        elif (a | b | c) == 0:
            state[f] = 0
        else:
            state[f] = 1


@ngjit
def clip_kernel(clip_v, faces, cross, outcode, near, gx, gy, out_clip, out_bary, out_face):
    """Clip faces against the near plane and the guard band into convex pieces (fans).

    Sutherland-Hodgman in homogeneous clip space, where attributes vary
    linearly; the winding of the face is kept. The guard band keeps screen
    coordinates small enough for exact edge functions; it lies far outside the
    image, so it cuts only huge faces.

    Parameters
    ----------
    clip_v : (V, 4) float64
        Clip-space vertex positions.
    faces : (F, 3) int64
    cross : (C,) int64
        Faces to clip (some corner outside some plane, none wholly outside one).
    outcode : (V,) int64
        Bit p set when the vertex is outside plane p (see ``_plane_distance``).
    near, gx, gy : float
    out_clip : (7 C, 3, 4) float64, output
        Clip positions of the new triangles' corners.
    out_bary : (7 C, 3, 3) float64, output
        Barycentric weights of each new corner with respect to its face.
    out_face : (7 C,) int64, output
        The face each new triangle came from.

    Returns
    -------
    int
        The number of triangles written.
    """
    poly_c = empty((9, 4), np.float64)  # polygon being clipped: up to 3 + 5 corners
    poly_b = empty((9, 3), np.float64)
    next_c = empty((9, 4), np.float64)
    next_b = empty((9, 3), np.float64)
    n = 0
    for q in range(cross.shape[0]):
        f = cross[q]
        code = 0
        for k in range(3):
            code |= outcode[faces[f, k]]
            for c in range(4):
                poly_c[k, c] = clip_v[faces[f, k], c]
            poly_b[k, 0] = poly_b[k, 1] = poly_b[k, 2] = 0.0
            poly_b[k, k] = 1.0
        m = 3
        for plane in range(5):
            if not (code >> plane) & 1 or m == 0:
                continue
            m2 = 0
            for k in range(m):
                k1 = (k + 1) % m
                da = _plane_distance(poly_c[k, 0], poly_c[k, 1], poly_c[k, 3], plane, near, gx, gy)
                db = _plane_distance(poly_c[k1, 0], poly_c[k1, 1], poly_c[k1, 3], plane, near, gx, gy)
                if da >= 0.0:  # corner k is kept
                    for c in range(4):
                        next_c[m2, c] = poly_c[k, c]
                    for c in range(3):
                        next_b[m2, c] = poly_b[k, c]
                    m2 += 1
                if (da >= 0.0) != (db >= 0.0):  # the edge k -> k1 crosses the plane at t
                    t = da / (da - db)
                    for c in range(4):
                        next_c[m2, c] = (1.0 - t) * poly_c[k, c] + t * poly_c[k1, c]
                    for c in range(3):
                        next_b[m2, c] = (1.0 - t) * poly_b[k, c] + t * poly_b[k1, c]
                    if plane == 0:
                        next_c[m2, 3] = near
                    m2 += 1
            m = m2
            for k in range(m):
                for c in range(4):
                    poly_c[k, c] = next_c[k, c]
                for c in range(3):
                    poly_b[k, c] = next_b[k, c]
        for j in range(1, m - 1):  # fan (0, j, j + 1)
            for c in range(4):
                out_clip[n, 0, c] = poly_c[0, c]
                out_clip[n, 1, c] = poly_c[j, c]
                out_clip[n, 2, c] = poly_c[j + 1, c]
            for c in range(3):
                out_bary[n, 0, c] = poly_b[0, c]
                out_bary[n, 1, c] = poly_b[j, c]
                out_bary[n, 2, c] = poly_b[j + 1, c]
            out_face[n] = f
            n += 1
    return n


@ngjit
def setup_range(lo, hi, screen, faces, state, clip_c, width, height, cull, sxy, inv_w, plane, bbox, ok):
    """Screen positions, 1 / w, interpolation planes and pixel bounding box of triangles lo..hi-1.

    Triangles 0..F-1 are the mesh faces (drawn when ``state`` is 0), F..T-1
    the near-clipped pieces ``clip_c``.

    Parameters
    ----------
    lo, hi : int
        The triangles to set up.
    screen : (V, 5) float64
        The vertices' screen positions and 1 / w, from ``project_range``.
    faces : (F, 3) int64
    state : (F,) int8
        From ``classify_range``.
    clip_c : (T - F, 3, 4) float64
    width, height : int
    cull : bool
        Drop triangles seen from the back (clockwise on screen).
    sxy : (T, 3, 2) float64, output
        Snapped screen x (column) and y (row, down) of the corners, for the
        coverage test.
    inv_w : (T, 3) float64, output
        1 / clip w of the corners.
    plane : (T, 3, 3) float64, output
        For interpolation, from the exact (not snapped) screen positions: row k
        holds A, B, C with ``A x + B y + C = lambda_k(x, y) / w_k``, lambda_k the
        screen-space barycentric weight of corner k (paper eq. 6); dividing
        by their sum makes the weights perspective correct.
    bbox : (T, 4) int32, output
        Covered pixel range: column min, column max, row min, row max.
    ok : (T,) bool, output
        Whether the triangle is to be rasterised.
    """
    n_faces = faces.shape[0]
    for t in range(lo, hi):
        ok[t] = False
        if t < n_faces and state[t] != 0:
            continue
        good = True
        for k in range(3):
            if t < n_faces:  # a vertex: its screen position is made once
                v = faces[t, k]
                fx, fy, sx, sy, iw = screen[v, 0], screen[v, 1], screen[v, 2], screen[v, 3], screen[v, 4]
            else:
                w = clip_c[t - n_faces, k, 3]
                fx = fy = sx = sy = iw = np.nan
                if w > 0.0:
                    fx, fy, sx, sy = screen_point(clip_c[t - n_faces, k, 0], clip_c[t - n_faces, k, 1], w, width,
                                                  height)
                    iw = 1.0 / w
            if not (iw > 0.0 and abs(fx) < 1e9 and abs(fy) < 1e9):  # behind the camera, or far outside
                good = False
                break
            plane[t, k, 0] = fx  # exact position, kept here until the plane is made
            plane[t, k, 1] = fy
            sxy[t, k, 0] = sx
            sxy[t, k, 1] = sy
            inv_w[t, k] = iw
        if not good:
            continue
        ax, ay = sxy[t, 0, 0], sxy[t, 0, 1]
        bx, by = sxy[t, 1, 0], sxy[t, 1, 1]
        cx, cy = sxy[t, 2, 0], sxy[t, 2, 1]
        # twice the signed area, > 0 for faces counter-clockwise in NDC (front faces)
        area2 = (cx - ax) * (by - ay) - (cy - ay) * (bx - ax)
        if area2 == 0.0 or (cull and area2 < 0.0):
            continue
        # lambda_k(x, y): the sub-triangle opposite corner k over the whole (eq. 6)
        x0, y0 = plane[t, 0, 0], plane[t, 0, 1]
        x1, y1 = plane[t, 1, 0], plane[t, 1, 1]
        x2, y2 = plane[t, 2, 0], plane[t, 2, 1]
        exact2 = (x2 - x0) * (y1 - y0) - (y2 - y0) * (x1 - x0)
        if exact2 == 0.0:
            continue
        for k in range(3):
            # the edge opposite corner k runs from (sx, sy) to (ex, ey)
            if k == 0:
                sx, sy, ex, ey = x1, y1, x2, y2
            elif k == 1:
                sx, sy, ex, ey = x2, y2, x0, y0
            else:
                sx, sy, ex, ey = x0, y0, x1, y1
            scale = inv_w[t, k] / exact2
            plane[t, k, 0] = (ey - sy) * scale
            plane[t, k, 1] = -(ex - sx) * scale
            plane[t, k, 2] = (sy * (ex - sx) - sx * (ey - sy)) * scale
        # pixels whose centre (j + 0.5, i + 0.5) lies in the bounding box
        j0 = most(0, np.int64(np.ceil(least(least(ax, bx), cx) - 0.5)))
        j1 = least(width - 1, np.int64(np.floor(most(most(ax, bx), cx) - 0.5)))
        i0 = most(0, np.int64(np.ceil(least(least(ay, by), cy) - 0.5)))
        i1 = least(height - 1, np.int64(np.floor(most(most(ay, by), cy) - 0.5)))
        if j0 > j1 or i0 > i1:
            continue
        bbox[t, 0], bbox[t, 1], bbox[t, 2], bbox[t, 3] = j0, j1, i0, i1
        ok[t] = True


@inlined
def bin_count_range(c0, c1, chunk, bbox, ok, band_h, counts):
    """Count, for triangle chunks c0..c1-1 (``chunk`` triangles each), the triangles touching each band.

    Parameters
    ----------
    c0, c1, chunk : int
    bbox : (T, 4) int32
    ok : (T,) bool
    band_h : int
        Rows per band.
    counts : (C, B) int64, output
        Row c: how many triangles of chunk c touch each of the B bands.
    """
    n = ok.shape[0]
    for c in range(c0, c1):
        for b in range(counts.shape[1]):  # (loops, not slices: slices compile several times slower)
            counts[c, b] = 0
        for t in range(c * chunk, least(n, (c + 1) * chunk)):
            if ok[t]:
                for b in range(bbox[t, 2] // band_h, bbox[t, 3] // band_h + 1):
                    counts[c, b] += 1


@ngjit
def setup_count_range(c0, c1, chunk, screen, faces, state, clip_c, width, height, cull, sxy, inv_w, plane, bbox,
                      ok, band_h, counts):
    """``setup_range`` of the triangle chunks c0..c1-1 (``chunk`` triangles each), each chunk then counted
    by ``bin_count_range`` while its boxes are still in cache (arguments as there)."""
    n = ok.shape[0]
    for c in range(c0, c1):
        setup_range(c * chunk, least(n, (c + 1) * chunk), screen, faces, state, clip_c, width, height, cull, sxy,
                    inv_w, plane, bbox, ok)
        bin_count_range(c, c + 1, chunk, bbox, ok, band_h, counts)


@ngjit
def bin_fill_range(c0, c1, chunk, bbox, ok, band_h, offsets, items):
    """List the triangles of chunks c0..c1-1 in their bands, in triangle order.

    ``offsets[c, b]`` is where chunk c's triangles of band b start in ``items``
    (the band's start plus the counts of the earlier chunks), so every band's
    list ends up in triangle order whatever order the chunks run in.
    """
    n = ok.shape[0]
    fill = empty(offsets.shape[1], np.int64)
    for c in range(c0, c1):
        for b in range(offsets.shape[1]):
            fill[b] = offsets[c, b]
        for t in range(c * chunk, least(n, (c + 1) * chunk)):
            if ok[t]:
                for b in range(bbox[t, 2] // band_h, bbox[t, 3] // band_h + 1):
                    items[fill[b]] = t
                    fill[b] += 1


@llvm_inlined
def draw_triangle(t, ax, ay, wa, bx, by, wb, cx, cy, wc, inv_area, j0, j1, i0, i1, r0, inv_far, zbuf, ids):
    """Z-buffer triangle t, counter-clockwise on screen, over rows i0..i1 and columns j0..j1 of its band.

    Corners (x, y, 1 / w); ``inv_area`` is 1 / twice its (positive) area;
    ``zbuf`` (rows of the band from row r0) holds the interpolated 1 / w of
    what ``ids`` shows. A pixel takes t where t is nearer than what is there,
    or as near and earlier in triangle order (so the result does not depend
    on the order the triangles are drawn in), and not beyond the far plane.
    """
    # edge functions E(p) = (p.x - s.x) (e.y - s.y) - (p.y - s.y) (e.x - s.x)
    # of the edges b->c, c->a, a->b (each opposite corner a, b, c)
    # top-left rule: a pixel centre exactly on an edge belongs to the triangle
    # when the edge is a left edge (dy > 0) or a top edge (dy == 0, dx < 0);
    # y points down and the inside is where the edge functions are positive.
    # Edge functions are exact multiples of 2^-16 (centres on a 1/2 grid,
    # corners on a 1/256 grid), so "e > 0" is "e >= 2^-16".
    bias0 = 0.0 if (cy - by) > 0.0 or ((cy - by) == 0.0 and (cx - bx) < 0.0) else EDGE_STEP
    bias1 = 0.0 if (ay - cy) > 0.0 or ((ay - cy) == 0.0 and (ax - cx) < 0.0) else EDGE_STEP
    bias2 = 0.0 if (by - ay) > 0.0 or ((by - ay) == 0.0 and (bx - ax) < 0.0) else EDGE_STEP
    px = j0 + 0.5
    for i in range(i0, i1 + 1):
        py = i + 0.5
        e0 = (px - bx) * (cy - by) - (py - by) * (cx - bx)
        e1 = (px - cx) * (ay - cy) - (py - cy) * (ax - cx)
        e2 = (px - ax) * (by - ay) - (py - ay) * (bx - ax)
        zrow, row = np.uint64(i - r0), np.uint64(i)  # (unsigned: no negative-index wraparound code)
        inside = False
        for j in range(j0, j1 + 1):
            if (e0 >= bias0) & (e1 >= bias1) & (e2 >= bias2):
                inside = True
                z = (e0 * wa + e1 * wb + e2 * wc) * inv_area  # 1 / w at the pixel
                col = np.uint64(j)
                zb = zbuf[zrow, col]
                if (z > zb or (z == zb and t < ids[row, col])) and z >= inv_far:
                    zbuf[zrow, col] = z
                    ids[row, col] = t
            elif inside:  # the pixels inside a row of a triangle are consecutive: the rest are outside
                break
            # one pixel right: each edge function grows by its edge's dy
            e0 += cy - by
            e1 += ay - cy
            e2 += by - ay


@inlined
def tile_minima(zbuf, n_rows, zmin):
    """``zmin[ti, tj]``: the smallest of ``zbuf`` (its first n_rows rows) over each ZTILE x ZTILE tile."""
    width = zbuf.shape[1]
    for ti in range(zmin.shape[0]):
        for tj in range(zmin.shape[1]):
            m = np.inf
            for i in range(ti * ZTILE, least((ti + 1) * ZTILE, n_rows)):
                for j in range(tj * ZTILE, least((tj + 1) * ZTILE, width)):
                    m = least(m, zbuf[i, j])
            zmin[ti, tj] = m


@ngjit
def raster_bands(b0, b1, sxy, inv_w, bbox, starts, items, band_h, inv_far, ids):
    """Z-buffer rasterisation: the nearest triangle at every pixel centre.

    Each band draws its front faces (counter-clockwise on screen) first, then
    its back faces, skipping those that lie behind what is drawn in every
    ZTILE x ZTILE tile of their box (most of a closed mesh's: the 1 / w of a
    triangle is at most its corners' largest). As ``draw_triangle`` breaks ties
    by triangle order, the image is that of drawing the triangles in order.

    Parameters
    ----------
    b0, b1 : int
        The bands to draw (bands are independent: run them in parallel).
    sxy : (T, 3, 2) float64
    inv_w : (T, 3) float64
    bbox : (T, 4) int32
    starts : (B + 1,) int64
    items : (N,) int64
        Triangles per band, from ``bin_fill_range``.
    band_h : int
        Rows per band.
    inv_far : float
        Pixels with interpolated 1 / w below 1 / far are beyond the far plane.
    ids : (H, W) int32, output
        Triangle drawn at each pixel. On equal depth the earlier triangle wins.
    """
    height, width = ids.shape
    zbuf = empty((band_h, width), np.float64)  # interpolated 1 / w of the band: larger is nearer
    zmin = empty((-(-band_h // ZTILE), -(-width // ZTILE)), np.float64)
    widest = 0
    for b in range(b0, b1):
        widest = most(widest, starts[b + 1] - starts[b])
    back = empty(widest, np.int64)  # the band's back faces
    for b in range(b0, b1):
        r0 = b * band_h
        r1 = least(r0 + band_h, height)
        zbuf[:] = -1.0
        for i in range(r0, r1):  # background until a triangle is drawn
            for j in range(width):
                ids[i, j] = -1
        n_back = 0
        for q in range(starts[b], starts[b + 1]):
            t = items[q]
            ax, ay, wa = sxy[t, 0, 0], sxy[t, 0, 1], inv_w[t, 0]
            bx, by, wb = sxy[t, 1, 0], sxy[t, 1, 1], inv_w[t, 1]
            cx, cy, wc = sxy[t, 2, 0], sxy[t, 2, 1], inv_w[t, 2]
            area2 = (cx - ax) * (by - ay) - (cy - ay) * (bx - ax)
            if area2 < 0.0:  # a back face: later
                back[n_back] = t
                n_back += 1
                continue
            draw_triangle(t, ax, ay, wa, bx, by, wb, cx, cy, wc, 1.0 / area2, bbox[t, 0], bbox[t, 1],
                          most(bbox[t, 2], r0), least(bbox[t, 3], r1 - 1), r0, inv_far, zbuf, ids)
        if n_back == 0:
            continue
        tile_minima(zbuf, r1 - r0, zmin)  # a lower bound of zbuf from now on
        for q in range(n_back):
            t = back[q]
            wa, wb, wc = inv_w[t, 0], inv_w[t, 1], inv_w[t, 2]
            j0, j1 = bbox[t, 0], bbox[t, 1]
            i0, i1 = most(bbox[t, 2], r0), least(bbox[t, 3], r1 - 1)
            nearest = most(most(wa, wb), wc) * (1.0 + Z_SLACK)  # no pixel of t has a larger interpolated 1 / w
            hidden = True
            for ti in range((i0 - r0) // ZTILE, (i1 - r0) // ZTILE + 1):
                for tj in range(j0 // ZTILE, j1 // ZTILE + 1):
                    if not zmin[ti, tj] > nearest:
                        hidden = False
            if hidden:
                continue
            ax, ay = sxy[t, 0, 0], sxy[t, 0, 1]
            bx, by = sxy[t, 1, 0], sxy[t, 1, 1]
            cx, cy = sxy[t, 2, 0], sxy[t, 2, 1]
            area2 = (cx - ax) * (by - ay) - (cy - ay) * (bx - ax)
            # wound positively: corners b and c swapped
            draw_triangle(t, ax, ay, wa, cx, cy, wc, bx, by, wb, 1.0 / -area2, j0, j1, i0, i1, r0, inv_far, zbuf,
                          ids)


@llvm_inlined
def sample_texture(texture, u, v, bilinear, repeat):
    """The colour (0..1) of ``texture`` at texture coordinates (u, v), nearest texel or bilinear.

    The origin is bottom-left and texel centres are at half-integers. ``repeat``
    wraps u and v to 0..1 and the texels; otherwise u and v are clamped to -1..2
    (the texel indices stay small) and the texels to the edge.
    """
    th, tw = texture.shape[0], texture.shape[1]
    if repeat:
        u -= np.floor(u)
        v -= np.floor(v)
    else:
        u = least(most(u, -1.0), 2.0)
        v = least(most(v, -1.0), 2.0)
    if bilinear:
        x = u * tw - 0.5
        y = (1.0 - v) * th - 0.5
        x0 = np.floor(x)
        y0 = np.floor(y)
        fx, fy = x - x0, y - y0
        ca, ra = np.int64(x0), np.int64(y0)
        cb, rb = ca + 1, ra + 1
        if repeat:
            ca, cb, ra, rb = ca % tw, cb % tw, ra % th, rb % th
        else:  # clamp to edge
            ca, cb = least(most(ca, 0), tw - 1), least(most(cb, 0), tw - 1)
            ra, rb = least(most(ra, 0), th - 1), least(most(rb, 0), th - 1)
        ca, cb, ra, rb = np.uint64(ca), np.uint64(cb), np.uint64(ra), np.uint64(rb)  # (no wraparound code)
        w00, w01 = (1 - fx) * (1 - fy), fx * (1 - fy)
        w10, w11 = (1 - fx) * fy, fx * fy
        tr = (w00 * texture[ra, ca, 0] + w01 * texture[ra, cb, 0]
              + w10 * texture[rb, ca, 0] + w11 * texture[rb, cb, 0]) * INV255
        tg = (w00 * texture[ra, ca, 1] + w01 * texture[ra, cb, 1]
              + w10 * texture[rb, ca, 1] + w11 * texture[rb, cb, 1]) * INV255
        tb = (w00 * texture[ra, ca, 2] + w01 * texture[ra, cb, 2]
              + w10 * texture[rb, ca, 2] + w11 * texture[rb, cb, 2]) * INV255
    else:
        ca, ra = np.int64(np.floor(u * tw)), np.int64(np.floor((1.0 - v) * th))
        if repeat:
            ca, ra = ca % tw, ra % th
        else:
            ca, ra = least(most(ca, 0), tw - 1), least(most(ra, 0), th - 1)
        tr, tg, tb = texture[ra, ca, 0] * INV255, texture[ra, ca, 1] * INV255, texture[ra, ca, 2] * INV255
    return tr, tg, tb


@llvm_inlined
def surface_normal(f, u0, u1, u2, smooth, normals, normal_index, face_n):
    """The unit normal of face f at weights (u0, u1, u2) of its corners.

    ``smooth``: the corner normals ``normals[normal_index[f]]`` interpolated and
    renormalised (the face normal where they cancel); else ``face_n[f]``.
    """
    if smooth:
        na, nb, nc = np.uint64(normal_index[f, 0]), np.uint64(normal_index[f, 1]), np.uint64(normal_index[f, 2])
        nx = u0 * normals[na, 0] + u1 * normals[nb, 0] + u2 * normals[nc, 0]
        ny = u0 * normals[na, 1] + u1 * normals[nb, 1] + u2 * normals[nc, 1]
        nz = u0 * normals[na, 2] + u1 * normals[nb, 2] + u2 * normals[nc, 2]
        nl = np.sqrt(nx * nx + ny * ny + nz * nz)
        if nl > 0.0:
            nl = 1.0 / nl
            nx, ny, nz = nx * nl, ny * nl, nz * nl
        else:
            nx, ny, nz = face_n[f, 0], face_n[f, 1], face_n[f, 2]
    else:
        nx, ny, nz = face_n[f, 0], face_n[f, 1], face_n[f, 2]
    return nx, ny, nz


@llvm_inlined
def light_sum(s, normal, position, to_eye, ambient, member, dir_l, dir_c, pt_pos, pt_c, pt_att, specular,
              shininess):
    """The diffuse and the specular light (r, g, b) of image s at a surface point (paper eq. 7).

    Diffuse: ``ambient[s]`` + the sum over the lights of image s (``member[s]``)
    of colour x intensity x N . L where positive; point lights attenuate with
    the distance d as 1 / (a0 + a1 d + a2 d^2). Specular (``specular`` > 0):
    Blinn-Phong, ``specular`` x (N . H)^shininess with the half vector H of L
    and ``to_eye`` (the unit vector toward the viewer). ``position`` is the
    world position (point lights).
    """
    nx, ny, nz = normal
    wx, wy, wz = position
    ex, ey, ez = to_eye
    n_dir = dir_l.shape[0]
    dr, dg, db = ambient[s, 0], ambient[s, 1], ambient[s, 2]  # diffuse light
    spec_r = spec_g = spec_b = 0.0  # specular light
    for m in range(n_dir + pt_pos.shape[0]):
        if not member[s, m]:  # not a light of image s
            continue
        if m < n_dir:
            lx, ly, lz = dir_l[m, 0], dir_l[m, 1], dir_l[m, 2]
            cr, cg, cb = dir_c[m, 0], dir_c[m, 1], dir_c[m, 2]
        else:
            p = m - n_dir
            lx, ly, lz = pt_pos[p, 0] - wx, pt_pos[p, 1] - wy, pt_pos[p, 2] - wz
            dist = np.sqrt(lx * lx + ly * ly + lz * lz)
            if dist == 0.0:
                continue  # this light does not reach P
            lx, ly, lz = lx / dist, ly / dist, lz / dist
            # the fall-off's denominator is > 0 (lights.py), but a + b d + c d^2 can underflow to 0 next to
            # the light: 1e300 then (saturated, not inf, whose products with 0 would be nan)
            att = 1.0 / most(pt_att[p, 0] + pt_att[p, 1] * dist + pt_att[p, 2] * dist * dist, 1e-300)
            cr, cg, cb = pt_c[p, 0] * att, pt_c[p, 1] * att, pt_c[p, 2] * att
        ndl = nx * lx + ny * ly + nz * lz  # Lambert: cos theta = N . L
        if ndl <= 0.0:
            continue  # this light does not reach P
        dr += cr * ndl
        dg += cg * ndl
        db += cb * ndl
        if specular > 0.0:  # Blinn-Phong with the half vector H
            hx, hy, hz = lx + ex, ly + ey, lz + ez
            hl = np.sqrt(hx * hx + hy * hy + hz * hz)
            if hl > 0.0:
                ndh = (nx * hx + ny * hy + nz * hz) / hl
                if ndh > 0.0:
                    w = specular * ndh ** shininess
                    spec_r += w * cr
                    spec_g += w * cg
                    spec_b += w * cb
    return (dr, dg, db), (spec_r, spec_g, spec_b)


@ngjit
def shade_rows(r0, r1, ids, ssaa, plane, n_faces, clip_face, clip_bary, vertices, faces, uvs, face_n, normals,
               normal_index, smooth, texture, bilinear, repeat, dir_l, dir_c, pt_pos, pt_c, pt_att, specular,
               shininess, eye, background, ambient, member, image, depth, want_depth, many):
    """Deferred shading of every pixel (paper eq. 5-7), averaging ``ssaa`` x ``ssaa`` samples.

    One pass makes S images of the same view, each under its own set of the
    lights (``member``) and its own ambient light: the interpolation and the
    texture lookup are done once per sample, the light sum once per image
    (``sample_texture``, ``surface_normal``, ``light_sum``).

    Parameters
    ----------
    r0, r1 : int
        The output rows to shade (rows are independent: run them in parallel).
    ids : (ssaa H, ssaa W) int32
        Triangle at each sample, -1 for background.
    ssaa : int or None
        None for 1 (see ``many``).
    plane : (T, 3, 3) float64
        Interpolation planes of the triangles, from ``setup_range``.
    n_faces : int
        Triangles below ``n_faces`` are mesh faces; the others are near-clipped
        pieces ``k = t - n_faces`` of face ``clip_face[k]`` with corner weights
        ``clip_bary[k]`` (3, 3).
    vertices : (V, 3) float64
    faces : (F, 3) int64
    uvs : (F, 3, 2) float64, origin bottom-left
    face_n : (F, 3) float64
    normals : (N, 3) float64
    normal_index : (F, 3) int64
        Smooth shading interpolates ``normals[normal_index[f, k]]`` (renormalised per pixel).
    smooth : True or None
        Interpolated corner normals instead of ``face_n`` (None: not; see ``many``).
    texture : (h, w, 3) uint8
    bilinear, repeat : True or None
        Bilinear sampling, repeating texture (None: not; see ``many``).
    dir_l, dir_c : (D, 3) float64
        Unit vectors toward directional lights; their colour x intensity.
    pt_pos, pt_c, pt_att : (P, 3) float64
        Point light positions, colour x intensity, attenuation coefficients.
    specular : float or None
        None for 0 (see ``many``).
    shininess : float
    eye : (3,) float64
    background : (3,) float64, 0..255
    ambient : (S, 3) float64
        The ambient light of each image.
    member : (S, D + P) bool
        The lights of each image (directional lights first).
    image : (S, H, W, 3) uint8, output
        Mean of the samples on the 0..255 scale, rounded half up.
    depth : (H, W) float64, output (ignored unless ``want_depth``)
        View-space distance along the camera axis of the nearest sample, inf
        where nothing is drawn.
    want_depth : True or None
        Whether to write ``depth`` (None: not; see ``many``).
    many : None or True
        None when there is one image. The options given as None are constants
        to numba, which compiles the kernel once per combination, with their
        branches and loops folded away: one set of lights (10-15 % faster),
        ``ssaa`` 1, no specular light, and the texture and normal options of
        the common case, no depth image (scene A of bench/render.py: 30 %
        faster).
    """
    n_sets = 1 if many is None else image.shape[0]
    ssaa = 1 if ssaa is None else ssaa
    specular = 0.0 if specular is None else specular
    smooth, bilinear, repeat = smooth is not None, bilinear is not None, repeat is not None
    width = image.shape[2]
    scale = 255.0 / (ssaa * ssaa)
    need_position = specular > 0.0 or pt_pos.shape[0] > 0
    acc = empty((n_sets, 3), np.float64)  # sums over the samples of a pixel, images 1.. (image 0 sums in scalars)
    ex = ey = ez = 0.0
    # (loop invariants LLVM does not hoist: it cannot tell that writing the image leaves them unchanged)
    back_r, back_g, back_b = background[0] / 255.0, background[1] / 255.0, background[2] / 255.0
    for i in range(r0, r1):
        for j in range(width):
            a0r = a0g = a0b = 0.0
            for s in range(1, n_sets):  # (element-wise: a slice would be a view, with its reference counting)
                acc[s, 0] = acc[s, 1] = acc[s, 2] = 0.0
            dmin = np.inf
            for si in range(ssaa):
                py = i * ssaa + si + 0.5
                for sj in range(ssaa):
                    px = j * ssaa + sj + 0.5
                    t = ids[i * ssaa + si, j * ssaa + sj]
                    if t < 0:
                        a0r += back_r
                        a0g += back_g
                        a0b += back_b
                        for s in range(1, n_sets):
                            acc[s, 0] += back_r
                            acc[s, 1] += back_g
                            acc[s, 2] += back_b
                        continue
                    # screen-space barycentric weights (paper eq. 6) over w, per corner
                    q0 = plane[t, 0, 0] * px + plane[t, 0, 1] * py + plane[t, 0, 2]
                    q1 = plane[t, 1, 0] * px + plane[t, 1, 1] * py + plane[t, 1, 2]
                    q2 = plane[t, 2, 0] * px + plane[t, 2, 1] * py + plane[t, 2, 2]
                    qs = q0 + q1 + q2  # 1 / w at the pixel
                    d = 1.0 / qs  # view-space depth
                    # perspective-correct weights u, v, w with respect to the mesh face (paper eq. 5)
                    q0, q1, q2 = q0 * d, q1 * d, q2 * d
                    # (indices as unsigned integers: numba adds no negative-index wraparound)
                    if t < n_faces:
                        f = np.uint64(t)
                        u0, u1, u2 = q0, q1, q2
                    else:  # a clipped piece of face f: its corners are weighted corners of f
                        k = t - n_faces
                        f = np.uint64(clip_face[k])
                        u0 = q0 * clip_bary[k, 0, 0] + q1 * clip_bary[k, 1, 0] + q2 * clip_bary[k, 2, 0]
                        u1 = q0 * clip_bary[k, 0, 1] + q1 * clip_bary[k, 1, 1] + q2 * clip_bary[k, 2, 1]
                        u2 = q0 * clip_bary[k, 0, 2] + q1 * clip_bary[k, 1, 2] + q2 * clip_bary[k, 2, 2]
                    va, vb, vc = faces[f, 0], faces[f, 1], faces[f, 2]
                    # texture coordinates -> texel colour (sample_texture), surface normal N
                    u = u0 * uvs[f, 0, 0] + u1 * uvs[f, 1, 0] + u2 * uvs[f, 2, 0]
                    v = u0 * uvs[f, 0, 1] + u1 * uvs[f, 1, 1] + u2 * uvs[f, 2, 1]
                    tr, tg, tb = sample_texture(texture, u, v, bilinear, repeat)
                    nx, ny, nz = surface_normal(f, u0, u1, u2, smooth, normals, normal_index, face_n)
                    # world position P (point lights, specular)
                    wx = wy = wz = 0.0
                    if need_position:
                        wx = u0 * vertices[va, 0] + u1 * vertices[vb, 0] + u2 * vertices[vc, 0]
                        wy = u0 * vertices[va, 1] + u1 * vertices[vb, 1] + u2 * vertices[vc, 1]
                        wz = u0 * vertices[va, 2] + u1 * vertices[vb, 2] + u2 * vertices[vc, 2]
                    if specular > 0.0:  # unit vector toward the viewer
                        ex, ey, ez = eye[0] - wx, eye[1] - wy, eye[2] - wz
                        el = np.sqrt(ex * ex + ey * ey + ez * ez)
                        if el > 0.0:
                            ex, ey, ez = ex / el, ey / el, ez / el
                    for s in range(n_sets):  # the light sum of each image
                        (dr, dg, db), (spec_r, spec_g, spec_b) = light_sum(
                            s, (nx, ny, nz), (wx, wy, wz), (ex, ey, ez), ambient, member, dir_l, dir_c, pt_pos, pt_c,
                            pt_att, specular, shininess)
                        cr = least(most(tr * dr + spec_r, 0.0), 1.0)
                        cg = least(most(tg * dg + spec_g, 0.0), 1.0)
                        cb = least(most(tb * db + spec_b, 0.0), 1.0)
                        if s == 0:
                            a0r += cr
                            a0g += cg
                            a0b += cb
                        else:
                            acc[s, 0] += cr
                            acc[s, 1] += cg
                            acc[s, 2] += cb
                    dmin = least(dmin, d)
            image[0, i, j, 0] = np.uint8(least(np.floor(a0r * scale + 0.5), 255.0))
            image[0, i, j, 1] = np.uint8(least(np.floor(a0g * scale + 0.5), 255.0))
            image[0, i, j, 2] = np.uint8(least(np.floor(a0b * scale + 0.5), 255.0))
            for s in range(1, n_sets):
                image[s, i, j, 0] = np.uint8(least(np.floor(acc[s, 0] * scale + 0.5), 255.0))
                image[s, i, j, 1] = np.uint8(least(np.floor(acc[s, 1] * scale + 0.5), 255.0))
                image[s, i, j, 2] = np.uint8(least(np.floor(acc[s, 2] * scale + 0.5), 255.0))
            if want_depth is not None:
                depth[i, j] = dmin
