"""Stage 7: render a textured mesh under lights on the CPU (paper eq. 5-7, Fig. 10).

``render`` is a deferred rasteriser: a z-buffer pass finds the nearest triangle
at every pixel centre (edge functions, top-left fill rule, faces crossing the
near plane clipped), then a shading pass interpolates UVs, normals and positions
with perspective-correct barycentric weights, samples the texture and applies
Lambert light plus optional Blinn-Phong specular. Kernels live in
``texfuse._kernels.raster``; conventions are SPEC section 9.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from ._threads import in_parallel as _in_parallel
from .camera import Camera
from .errors import TexfuseError
from .geometry import weld
from .lights import DirectionalLight, PointLight, parse_light
from .params import RenderParams, check_value
from .progress import ensure

log = logging.getLogger("texfuse")

#: rows per band of the parallel z-buffer pass
BAND_ROWS = 16
#: faces reaching further than this outside the image are clipped (exact edge functions)
GUARD_PIXELS = 32768

def parse_size(size) -> tuple[int, int]:
    """``(W, H)`` from an int (square), a pair or text ``"WxH"``; each side 1..16384 (``RenderParams.size``)."""
    return check_value(RenderParams, "size", size)


def _check_mesh(mesh):
    for name in ("vertices", "faces", "uvs", "texture"):
        if getattr(mesh, name, None) is None:
            raise TexfuseError(f"`textured_mesh` has no {name}: render needs a TexturedMesh "
                               "(see texfuse.map_texture)")
    # C-contiguous and writeable (copied only when not), so the kernels compile once
    vertices = np.require(mesh.vertices, np.float64, ("C", "W"))
    faces = np.require(mesh.faces, np.int64, ("C", "W"))
    uvs = np.require(mesh.uvs, np.float64, ("C", "W"))
    texture = np.require(mesh.texture, None, ("C", "W"))
    if len(faces) == 0:
        raise TexfuseError("`textured_mesh` has no faces: nothing to render")
    if texture.dtype != np.uint8 or texture.ndim != 3 or texture.shape[2] != 3:
        raise TexfuseError(f"`textured_mesh.texture` must be (h, w, 3) uint8, got {texture.shape} {texture.dtype}")
    if uvs.shape != (len(faces), 3, 2):
        raise TexfuseError(f"`textured_mesh.uvs` (shape {uvs.shape}) must have shape ({len(faces)}, 3, 2)")
    return vertices, faces, uvs, texture


def _as_lights(lights) -> list:
    """A list of light objects from one light, one spec string or a sequence of them."""
    if isinstance(lights, (DirectionalLight, PointLight, str)):
        lights = [lights]
    try:
        lights = list(lights or [])
    except TypeError:
        raise TexfuseError(f"`lights` must be a light or a sequence of lights, got {type(lights).__name__}") from None
    lights = [parse_light(light) if isinstance(light, str) else light for light in lights]
    for light in lights:
        if not isinstance(light, (DirectionalLight, PointLight)):
            raise TexfuseError(f"`lights` must hold DirectionalLight / PointLight objects or specs like "
                               f"'dir:1,-1,-1', got {type(light).__name__}")
    return lights


def _check_lights(lights):
    lights = _as_lights(lights)
    dirs = [l for l in lights if isinstance(l, DirectionalLight)]
    pts = [l for l in lights if isinstance(l, PointLight)]
    dir_l = np.array([l.to_light for l in dirs], dtype=np.float64).reshape(-1, 3)
    dir_c = np.array([l.color * l.intensity for l in dirs], dtype=np.float64).reshape(-1, 3)
    pt_pos = np.array([l.position for l in pts], dtype=np.float64).reshape(-1, 3)
    pt_c = np.array([l.color * l.intensity for l in pts], dtype=np.float64).reshape(-1, 3)
    pt_att = np.array([l.attenuation for l in pts], dtype=np.float64).reshape(-1, 3)
    return dir_l, dir_c, pt_pos, pt_c, pt_att


def mesh_normals(vertices, faces, uvs=None):
    """Unit face normals, smooth vertex normals and the faces that can be drawn (SPEC section 9).

    Vertex normals are the area-weighted mean of the normals of the faces around
    the vertex, with vertices welded by exact position so that UV seams do not
    crease the shading.

    Parameters
    ----------
    vertices : (V, 3) float64
    faces : (F, 3) int64
    uvs : (F, 3, 2) float64 or None

    Returns
    -------
    face_n : (F, 3) float64
        0 for faces with zero area or non-finite vertices or UVs.
    vert_n : (V, 3) float64
    face_ok : (F,) bool
        Faces with finite vertices and UVs and a non-zero area.
    n_bad : int
        The number of faces with non-finite vertices or UVs.
    """
    from ._kernels.raster import normals_kernel

    vertices = np.ascontiguousarray(vertices, dtype=np.float64)
    faces = np.ascontiguousarray(faces, dtype=np.int64)
    uvs = np.zeros((len(faces), 3, 2)) if uvs is None else np.ascontiguousarray(uvs, dtype=np.float64)
    group, n_groups = weld(vertices)
    face_n = np.empty((len(faces), 3))
    vert_n = np.empty((len(vertices), 3))
    face_ok = np.empty(len(faces), np.bool_)
    n_bad = normals_kernel(vertices, faces, uvs, group, n_groups, face_n, vert_n, face_ok)
    return face_n, vert_n, face_ok, n_bad


@dataclass
class _Raster:
    """The z-buffer pass: triangle ids per pixel and what shading needs of them."""

    ids: np.ndarray  # (H, W) int32, -1 for background
    plane: np.ndarray  # (T, 3, 3) float64, interpolation planes
    n_faces: int
    clip_face: np.ndarray  # (T - F,) int64
    clip_bary: np.ndarray  # (T - F, 3, 3) float64

    def face_ids(self) -> np.ndarray:
        """(H, W) int64: the mesh face drawn at each pixel, -1 for background."""
        tri = self.ids.astype(np.int64)
        faces = np.concatenate([np.arange(self.n_faces), self.clip_face, [-1]])
        return faces[np.where(tri < 0, len(faces) - 1, tri)]


def _rasterise(vertices, faces, face_ok, camera, width, height, cull) -> _Raster:
    """Project, clip (near plane, guard band) and z-buffer the faces where ``face_ok``."""
    from ._kernels.raster import (bin_count_kernel, bin_fill_kernel, classify_range, clip_kernel, project_range,
                                  raster_bands, setup_range)

    # world -> clip space; clip w is the distance along the view axis
    mvp = camera.projection_matrix(width / height) @ camera.view_matrix()
    # guard band: NDC bounds that keep screen positions within GUARD_PIXELS of the image
    gx, gy = 1.0 + 2.0 * GUARD_PIXELS / width, 1.0 + 2.0 * GUARD_PIXELS / height
    clip_v = np.empty((len(vertices), 4))
    outcode = np.empty(len(vertices), np.int64)
    state = np.empty(len(faces), np.int8)
    _in_parallel(project_range, len(vertices), vertices, mvp, camera.near, gx, gy, clip_v, outcode, min_chunk=4096)
    _in_parallel(classify_range, len(faces), faces, face_ok, outcode, state, min_chunk=4096)
    cross = np.flatnonzero(state == 1)
    clip_c = np.empty((7 * len(cross), 3, 4))
    clip_bary = np.empty((7 * len(cross), 3, 3))
    clip_face = np.empty(7 * len(cross), np.int64)
    n_clip = clip_kernel(clip_v, faces, cross, outcode, camera.near, gx, gy, clip_c, clip_bary, clip_face)
    clip_c, clip_bary, clip_face = clip_c[:n_clip], clip_bary[:n_clip], clip_face[:n_clip]

    n_tri = len(faces) + n_clip
    sxy = np.empty((n_tri, 3, 2))
    inv_w = np.empty((n_tri, 3))
    plane = np.empty((n_tri, 3, 3))
    bbox = np.empty((n_tri, 4), np.int64)
    ok = np.empty(n_tri, np.bool_)
    _in_parallel(setup_range, n_tri, clip_v, faces, state, clip_c, width, height, bool(cull), sxy, inv_w, plane,
                 bbox, ok, min_chunk=4096)

    n_bands = -(-height // BAND_ROWS)
    starts = np.empty(n_bands + 1, np.int64)
    bin_count_kernel(bbox, ok, BAND_ROWS, starts)
    items = np.empty(starts[-1], np.int64)
    bin_fill_kernel(bbox, ok, BAND_ROWS, starts, items)
    ids = np.full((height, width), -1, np.int32)
    _in_parallel(raster_bands, n_bands, sxy, inv_w, bbox, starts, items, BAND_ROWS, 1.0 / camera.far, ids)
    return _Raster(ids, plane, len(faces), clip_face, clip_bary)


def render(textured_mesh, camera=None, lights=(), size=(512, 512), shading="smooth", sampling="bilinear",
           wrap="clamp", ambient=0.1, specular=0.0, shininess=32, background=(0, 0, 0),
           cull_backfaces=False, ssaa=1, return_depth=False, progress=None):
    """Render a textured mesh under lights, on the CPU.

    Every pixel centre inside a face (edge functions, top-left fill rule) takes
    the nearest face (z-buffer); its colour is ``texel x (ambient + sum over
    lights of intensity x colour x max(0, N . L)) [+ specular]``, clamped to
    0..1, x 255 and rounded (SPEC sections 7 and 9).

    Parameters
    ----------
    textured_mesh : TexturedMesh
        Vertices (V, 3), faces (F, 3) counter-clockwise from the front, per-corner
        UVs (F, 3, 2) with origin bottom-left, texture (h, w, 3) uint8. It must
        have at least one face. Faces with non-finite vertices or UVs are
        skipped (with a log note); faces with zero area draw nothing.
    camera : Camera or None
        ``None`` frames the whole mesh (:meth:`Camera.frame`). A camera inside
        the mesh is allowed: it sees the inside, faces crossing the near plane
        are clipped there.
    lights : DirectionalLight, PointLight, a spec string or a sequence of them
        Specs as :func:`texfuse.lights.parse_light` reads them (``"dir:1,-1,-1"``,
        ``"point:0,2,3:intensity=0.5"``). May be empty: ambient light only.
    size : (W, H), int or "WxH"
        Output size; each side 1..16384 (supersampling included).
    shading : {"smooth", "flat"}
        ``flat`` uses each face's normal (paper Fig. 10a); ``smooth`` the
        welded, area-weighted vertex normals interpolated and renormalised per
        pixel (Fig. 10b). No two-sided lighting: back faces keep their normal.
    sampling : {"bilinear", "nearest"}
    wrap : {"clamp", "repeat"}
    ambient : float or (3,) float, >= 0
    specular : float, >= 0
        Blinn-Phong weight: ``specular x intensity x colour x max(0, N . H)^shininess``,
        white, only where N . L > 0. 0 turns it off.
    shininess : float, > 0
    background : (3,) 0..255
    cull_backfaces : bool
        Skip faces that are clockwise on screen.
    ssaa : int, 1..16
        Supersampling: render ``ssaa`` x the size, average ``ssaa^2`` samples per pixel.
    return_depth : bool
        Also return the depth image.
    progress : progress object or None

    Returns
    -------
    image : (H, W, 3) uint8
    depth : (H, W) float64, only with ``return_depth``
        View-space distance along the camera axis (the nearest sample with
        ``ssaa``), inf where nothing is drawn.

    Notes
    -----
    The passes run on ``numba.get_num_threads()`` threads (``NUMBA_NUM_THREADS``);
    the image does not depend on the thread count. Working memory is about
    220 bytes per face, 120 per vertex and 4 per sample (``ssaa^2`` per
    pixel), besides the mesh and the output.

    References
    ----------
    Paper eq. 5-6 (barycentric weights from sub-triangle areas), eq. 7 (Lambert),
    Fig. 10 (flat and smooth shading).

    Examples
    --------
    >>> import numpy as np
    >>> from texfuse import TexturedMesh, Camera, DirectionalLight, render
    >>> quad = TexturedMesh([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], [[0, 1, 2], [0, 2, 3]],
    ...                     np.array([[[0, 0], [1, 0], [1, 1]], [[0, 0], [1, 1], [0, 1]]]),
    ...                     np.full((2, 2, 3), 200, np.uint8))
    >>> img = render(quad, Camera((0, 0, 3), (0, 0, 0)), DirectionalLight((0, 0, -1)), size=(8, 8), ambient=0)
    >>> int(img[4, 4, 0])
    200
    """
    from ._kernels.raster import shade_rows

    # validate
    p = RenderParams(size=size, shading=shading, sampling=sampling, wrap=wrap, ambient=ambient, specular=specular,
                     shininess=shininess, background=background, cull_backfaces=cull_backfaces, ssaa=ssaa)
    vertices, faces, uvs, texture = _check_mesh(textured_mesh)
    (width, height), ssaa = p.size, p.ssaa
    if camera is None:
        camera = Camera.frame(vertices, aspect=width / height)
    elif not isinstance(camera, Camera):
        raise TexfuseError(f"`camera` must be a texfuse.Camera, got {type(camera).__name__}")
    dir_l, dir_c, pt_pos, pt_c, pt_att = _check_lights(lights)
    smooth, bilinear, repeat = p.shading == "smooth", p.sampling == "bilinear", p.wrap == "repeat"
    ambient, background = np.array(p.ambient), np.array(p.background)
    specular, shininess, cull_backfaces = p.specular, p.shininess, p.cull_backfaces
    progress = ensure(progress)

    # coerce: normals, faces that can be drawn
    with progress.stage("render: normals"):
        face_n, vert_n, face_ok, n_bad = mesh_normals(vertices, faces, uvs)
        if n_bad:
            log.warning("render: skipped %d faces with non-finite vertices or UVs", n_bad)

    # allocate + kernels
    ws, hs = width * ssaa, height * ssaa
    with progress.stage("render: rasterise"):
        r = _rasterise(vertices, faces, face_ok, camera, ws, hs, cull_backfaces)
    with progress.stage("render: shade"):
        image = np.empty((height, width, 3), np.uint8)
        depth = np.empty((height, width) if return_depth else (1, 1))
        _in_parallel(shade_rows, height, r.ids, ssaa, r.plane, r.n_faces, r.clip_face, r.clip_bary, vertices,
                     faces, uvs, face_n, vert_n, smooth, texture, bilinear, repeat, ambient, dir_l, dir_c, pt_pos,
                     pt_c, pt_att, specular, shininess, camera.eye, background, image, depth, bool(return_depth))
    return (image, depth) if return_depth else image


def render_per_light(textured_mesh, camera=None, lights=(), **kwargs) -> dict:
    """One render per light and one with all lights together (paper Fig. 11-13 e, f).

    Parameters
    ----------
    textured_mesh, camera, lights
        As for :func:`render`; ``camera=None`` frames the mesh once for all renders.
    **kwargs
        Passed to :func:`render` (``size``, ``shading``, ``ambient``, ...).

    Returns
    -------
    dict of str -> (H, W, 3) uint8
        ``"light1"``, ``"light2"``, ... in the order of ``lights``, then ``"all"``.
    """
    lights = _as_lights(lights)
    if camera is None:
        vertices, _, _, _ = _check_mesh(textured_mesh)
        w, h = parse_size(kwargs.get("size", (512, 512)))
        camera = Camera.frame(vertices, aspect=w / h)
    out = {f"light{k + 1}": render(textured_mesh, camera, [light], **kwargs) for k, light in enumerate(lights)}
    out["all"] = render(textured_mesh, camera, lights, **kwargs)
    return out
