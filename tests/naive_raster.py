"""Slow, obviously-correct references for the rasteriser, and the test scenes.

The reference renderer casts one ray per pixel centre and intersects it with
every face (Moller-Trumbore). The ray direction has view-space z = -1, so the
ray parameter is the view-space depth; hits closer than ``near`` or beyond
``far`` are dropped, which is what near-plane clipping and the far plane do.
World-space barycentric weights of the hit are the perspective-correct ones.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from texfuse.mesh import TexturedMesh


# ----------------------------------------------------------------------- scenes
def _seam_fix(u):
    """Per-corner u (F, 3): lift corners by 1 where a face straddles the seam."""
    u = u.copy()
    span = u.max(axis=1) - u.min(axis=1)
    bad = span > 0.5
    u[bad] = np.where(u[bad] < 0.5, u[bad] + 1.0, u[bad])
    return u


def sphere_uvs(vertices, faces):
    """(F, 3, 2) spherical-projection UVs, split at the seam."""
    p = vertices / np.linalg.norm(vertices, axis=1, keepdims=True)
    u = np.arctan2(p[:, 0], p[:, 2]) / (2 * np.pi) + 0.5
    v = np.arcsin(np.clip(p[:, 1], -1, 1)) / np.pi + 0.5
    return np.stack([_seam_fix(u[faces]), v[faces]], axis=2)


def torus_uvs(vertices, faces, major):
    """(F, 3, 2) UVs from the torus angles (axis z), split at both seams."""
    phi = np.arctan2(vertices[:, 1], vertices[:, 0])
    rho = np.hypot(vertices[:, 0], vertices[:, 1]) - major
    theta = np.arctan2(vertices[:, 2], rho)
    u = phi / (2 * np.pi) + 0.5
    v = theta / (2 * np.pi) + 0.5
    return np.stack([_seam_fix(u[faces]), _seam_fix(v[faces])], axis=2)


def icosphere(subdivisions, texture, radius=1.0):
    m = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    v, f = np.asarray(m.vertices), np.asarray(m.faces)
    return TexturedMesh(v, f, sphere_uvs(v, f), texture)


def torus(texture, major=1.0, minor=0.4, sections=48, tube=24):
    m = trimesh.creation.torus(major_radius=major, minor_radius=minor,
                               major_sections=sections, minor_sections=tube)
    v, f = np.asarray(m.vertices), np.asarray(m.faces)
    return TexturedMesh(v, f, torus_uvs(v, f, major), texture)


def plane(texture, n=8, size=2.0, uv_scale=1.0, y=0.0):
    """An n x n grid in the x-z plane at height y, facing +y, UVs 0..uv_scale."""
    s = np.linspace(-size / 2, size / 2, n + 1)
    x, z = np.meshgrid(s, s)
    vertices = np.stack([x.ravel(), np.full(x.size, y), z.ravel()], axis=1)
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    faces = np.concatenate([np.stack([a, d, c], 1), np.stack([a, c, b], 1)])  # counter-clockwise from +y
    uv = np.stack([(vertices[:, 0] / size + 0.5), (0.5 - vertices[:, 2] / size)], axis=1) * uv_scale
    return TexturedMesh(vertices, faces, uv[faces], texture)


# -------------------------------------------------------------------- reference
def naive_normals(vertices, faces):
    """Face normals and vertex normals welded with np.unique, area-weighted."""
    cross = np.cross(vertices[faces[:, 1]] - vertices[faces[:, 0]], vertices[faces[:, 2]] - vertices[faces[:, 0]])
    length = np.linalg.norm(cross, axis=1, keepdims=True)
    face_n = np.divide(cross, length, out=np.zeros_like(cross), where=length > 0)
    _, weld = np.unique(vertices, axis=0, return_inverse=True)
    weld = weld.ravel()
    acc = np.zeros((weld.max() + 1, 3))
    good = (length[:, 0] > 0)
    for k in range(3):
        np.add.at(acc, weld[faces[good, k]], cross[good])
    vn = acc[weld]
    ln = np.linalg.norm(vn, axis=1, keepdims=True)
    vert_n = np.divide(vn, ln, out=np.zeros_like(vn), where=ln > 0)
    return face_n, vert_n


def naive_corner_normals(vertices, faces, crease_angle=180.0):
    """(F, 3, 3) smooth-shading corner normals with a crease angle, one corner at a time (SPEC section 12).

    Corner (f, k) sums the area-weighted normals of the faces at the same
    position (welded with np.unique) whose unit normal is less than
    ``crease_angle`` degrees from f's (f itself always; every face at 180).
    """
    if crease_angle >= 180:
        face_n, vert_n = naive_normals(vertices, faces)
        return np.where(np.any(face_n != 0, axis=1)[:, None, None], vert_n[faces], 0.0)
    cross = np.cross(vertices[faces[:, 1]] - vertices[faces[:, 0]], vertices[faces[:, 2]] - vertices[faces[:, 0]])
    length = np.linalg.norm(cross, axis=1)
    good = length > 0
    unit = np.divide(cross, length[:, None], out=np.zeros_like(cross), where=good[:, None])
    _, weld = np.unique(vertices, axis=0, return_inverse=True)
    weld = weld.ravel()[faces]  # (F, 3) position of every corner
    around = {}
    for f in np.flatnonzero(good):
        for k in range(3):
            around.setdefault(weld[f, k], []).append(f)
    out = np.zeros((len(faces), 3, 3))
    for f in np.flatnonzero(good):
        for k in range(3):
            near = [g for g in around[weld[f, k]]
                    if g == f or crease_angle >= 180
                    or np.degrees(np.arccos(np.clip(unit[f] @ unit[g], -1, 1))) < crease_angle]
            total = cross[near].sum(axis=0)
            out[f, k] = total / np.linalg.norm(total)
    return out


def sample(texture, uv, bilinear, repeat):
    """Texture lookup at (N, 2) uv, texel centres at half-integers, v up; (N, 3) 0..1."""
    th, tw = texture.shape[:2]
    u, v = uv[:, 0], uv[:, 1]
    if repeat:
        u, v = u - np.floor(u), v - np.floor(v)
    tex = texture.astype(np.float64) / 255.0

    def fetch(row, col):
        if repeat:
            row, col = row % th, col % tw
        else:
            row, col = np.clip(row, 0, th - 1), np.clip(col, 0, tw - 1)
        return tex[row, col]

    if not bilinear:
        return fetch(np.floor((1 - v) * th).astype(int), np.floor(u * tw).astype(int))
    x = u * tw - 0.5
    y = (1 - v) * th - 0.5
    x0, y0 = np.floor(x), np.floor(y)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    x0, y0 = x0.astype(int), y0.astype(int)
    return ((1 - fx) * (1 - fy) * fetch(y0, x0) + fx * (1 - fy) * fetch(y0, x0 + 1)
            + (1 - fx) * fy * fetch(y0 + 1, x0) + fx * fy * fetch(y0 + 1, x0 + 1))


def naive_render(mesh, camera, lights, size, shading="smooth", sampling="bilinear", wrap="clamp",
                 ambient=0.1, specular=0.0, shininess=32, background=(0, 0, 0), cull_backfaces=False,
                 crease_angle=30.0):
    """Ray-cast reference of ``texfuse.render``.

    Returns
    -------
    image : (H, W, 3) uint8
    depth : (H, W) float64, inf where nothing is hit
    face : (H, W) int64, -1 where nothing is hit
    """
    from texfuse.lights import DirectionalLight

    width, height = size
    vertices, faces = mesh.vertices, mesh.faces
    view = camera.view_matrix()
    rot = view[:3, :3]  # world -> view rotation
    tan_y = np.tan(np.radians(camera.fov_y_deg) / 2)
    jj, ii = np.meshgrid(np.arange(width), np.arange(height))
    ndc_x = 2 * (jj.ravel() + 0.5) / width - 1
    ndc_y = 1 - 2 * (ii.ravel() + 0.5) / height
    d_view = np.stack([ndc_x * tan_y * width / height, ndc_y * tan_y, -np.ones_like(ndc_x)], axis=1)
    d = d_view @ rot  # world direction, view-space z = -1
    o = camera.eye
    best_t = np.full(len(d), np.inf)
    best_f = np.full(len(d), -1)
    best_b = np.zeros((len(d), 3))
    for f, (a, b, c) in enumerate(faces):
        p0, p1, p2 = vertices[a], vertices[b], vertices[c]
        if not np.all(np.isfinite([p0, p1, p2])):
            continue
        e1, e2 = p1 - p0, p2 - p0
        if np.linalg.norm(np.cross(e1, e2)) == 0:
            continue
        if cull_backfaces and np.dot(np.cross(e1, e2), p0 - o) >= 0:
            continue  # seen from behind
        pv = np.cross(d, e2)
        det = pv @ e1
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / det
            s = o - p0
            b1 = (pv @ s) * inv
            qv = np.cross(s, e1)
            b2 = (d @ qv) * inv
            t = (qv @ e2) * inv
        hit = (det != 0) & (b1 >= 0) & (b2 >= 0) & (b1 + b2 <= 1) & (t >= camera.near) & (t <= camera.far) & (t < best_t)
        best_t[hit] = t[hit]
        best_f[hit] = f
        best_b[hit] = np.stack([1 - b1[hit] - b2[hit], b1[hit], b2[hit]], axis=1)
    image = np.tile(np.asarray(background, np.float64), (len(d), 1))
    hit = best_f >= 0
    fh, bh = best_f[hit], best_b[hit]
    face_n, vert_n = naive_normals(vertices, faces)
    uv = np.einsum("nk,nkc->nc", bh, mesh.uvs[fh])
    tex = sample(mesh.texture, uv, sampling == "bilinear", wrap == "repeat")
    if shading == "smooth":
        n = np.einsum("nk,nkc->nc", bh, naive_corner_normals(vertices, faces, crease_angle)[fh])
        n /= np.linalg.norm(n, axis=1, keepdims=True)
    else:
        n = face_n[fh]
    p = np.einsum("nk,nkc->nc", bh, vertices[faces[fh]])
    view_dir = camera.eye - p
    view_dir /= np.linalg.norm(view_dir, axis=1, keepdims=True)
    diffuse = np.tile(np.broadcast_to(np.asarray(ambient, np.float64), (3,)), (len(p), 1))
    spec = np.zeros_like(diffuse)
    for light in lights:
        if isinstance(light, DirectionalLight):
            L = np.broadcast_to(-light.direction / np.linalg.norm(light.direction), p.shape)
            col = np.broadcast_to(light.color * light.intensity, p.shape)
        else:
            L = light.position - p
            dist = np.linalg.norm(L, axis=1, keepdims=True)
            L = L / dist
            a0, a1, a2 = light.attenuation
            col = light.color * light.intensity / (a0 + a1 * dist + a2 * dist ** 2)
        ndl = np.sum(n * L, axis=1, keepdims=True)
        lit = ndl > 0
        diffuse += np.where(lit, col * ndl, 0)
        if specular > 0:
            h = L + view_dir
            h /= np.linalg.norm(h, axis=1, keepdims=True)
            ndh = np.maximum(np.sum(n * h, axis=1, keepdims=True), 0)
            spec += np.where(lit, specular * col * ndh ** shininess, 0)
    image[hit] = np.clip(tex * diffuse + spec, 0, 1) * 255
    image = np.floor(image + 0.5).astype(np.uint8).reshape(height, width, 3)
    return image, best_t.reshape(height, width), best_f.reshape(height, width)


# ------------------------------------------------------------------- files
def read_glb(path):
    """The first primitive of a GLB, read with struct and numpy only (no texfuse, no trimesh).

    Returns
    -------
    dict
        ``json``, ``position (N, 3)``, ``normal (N, 3)`` or None, ``texcoord (N, 2)`` (glTF's v down)
        or None, ``indices (F, 3)``, ``png`` (bytes of the first image) or None.
    """
    import json
    import struct

    data = Path(path).read_bytes()
    magic, version, total = struct.unpack_from("<4sII", data, 0)
    assert magic == b"glTF" and version == 2 and total == len(data)
    n_json, _ = struct.unpack_from("<I4s", data, 12)
    doc = json.loads(data[20:20 + n_json])
    n_bin, _ = struct.unpack_from("<I4s", data, 20 + n_json)
    binary = data[28 + n_json:28 + n_json + n_bin]
    kinds = {5126: np.float32, 5125: np.uint32, 5123: np.uint16, 5121: np.uint8}
    sizes = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}

    def accessor(i):
        a = doc["accessors"][i]
        view = doc["bufferViews"][a["bufferView"]]
        start = view.get("byteOffset", 0) + a.get("byteOffset", 0)
        dtype = kinds[a["componentType"]]
        n = a["count"] * sizes[a["type"]]
        return np.frombuffer(binary, dtype, n, start).reshape(a["count"], -1).astype(np.float64)

    prim = doc["meshes"][0]["primitives"][0]
    attrs = prim["attributes"]
    png = None
    if doc.get("images"):
        view = doc["bufferViews"][doc["images"][0]["bufferView"]]
        png = binary[view.get("byteOffset", 0):view.get("byteOffset", 0) + view["byteLength"]]
    return {"json": doc, "position": accessor(attrs["POSITION"]),
            "normal": accessor(attrs["NORMAL"]) if "NORMAL" in attrs else None,
            "texcoord": accessor(attrs["TEXCOORD_0"]) if "TEXCOORD_0" in attrs else None,
            "indices": accessor(prim["indices"]).astype(np.int64).reshape(-1, 3), "png": png}
