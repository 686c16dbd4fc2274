"""Stage 7: render a textured mesh under lights on the CPU (paper eq. 5-7, Fig. 10).

``render`` is a deferred rasteriser in three steps, each a function here:

1. :func:`prepare` checks the mesh (at every call: a mesh changed after it
   was made is an error, not a crash), frames the camera and computes the
   normals shading uses (face normals, or corner normals with the crease
   angle, or the mesh's own); ``render`` sums the smooth normals on a
   thread of their own while it rasterises (only the face normals are
   needed for that);
2. :func:`rasterise` projects, clips (near plane, guard band) and z-buffers
   the faces: the :class:`Visibility` buffers hold the nearest triangle at
   every pixel centre (edge functions, top-left fill rule);
3. :func:`shade` interpolates UVs, normals and positions with
   perspective-correct barycentric weights, samples the texture and applies
   Lambert light plus optional Blinn-Phong specular, for one or several sets
   of lights at once (``render_per_light`` rasterises once for all).

Kernels live in ``texfuse._kernels.raster``; conventions are SPEC section 9.
"""

from __future__ import annotations

import contextlib
import logging
import os
import threading
from dataclasses import dataclass

import numpy as np

from ._threads import in_parallel as _in_parallel
from ._threads import thread_count as _thread_count
from .camera import Camera, check_extent
from .errors import TexfuseError
from .geometry import Workspace, scratch_array, face_normals, smooth_normals, unit_rows
from .lights import DirectionalLight, PointLight, parse_light
from .mesh import checked_arrays
from .params import RenderParams, check_value
from .progress import ensure

log = logging.getLogger("texfuse")

#: rows per band of the parallel z-buffer pass
BAND_ROWS = 32
#: faces reaching further than this outside the image are clipped (exact edge functions)
GUARD_PIXELS = 32768

# The scratch buffers of render / render_per_light, kept across calls (issue 14: faulting in
# ~200 bytes per face anew each call cost a fifth of a 1M-face render). One call at a time
# uses them; a concurrent call makes its own. Forgotten in a forked child.
_SHARED = Workspace()
_SHARED_LOCK = threading.Lock()


def _forget_buffers_in_child() -> None:
    global _SHARED, _SHARED_LOCK
    _SHARED, _SHARED_LOCK = Workspace(), threading.Lock()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_forget_buffers_in_child)


@contextlib.contextmanager
def _shared_buffers():
    """The shared Workspace when no other call holds it, else None (new arrays)."""
    lock = _SHARED_LOCK
    if not lock.acquire(blocking=False):
        yield None
        return
    try:
        yield _SHARED
    finally:
        lock.release()


def release_buffers() -> None:
    """Free the scratch buffers ``render`` keeps between calls (up to 1 GiB after a large mesh)."""
    with _SHARED_LOCK:
        _SHARED.clear()


def parse_size(size) -> tuple[int, int]:
    """``(W, H)`` from an int (square), a pair or text ``"WxH"``; each side 1..16384 (``RenderParams.size``)."""
    return check_value(RenderParams, "size", size)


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


def _light_arrays(lights):
    """The lights as the shading kernel takes them: directional lights first, then point lights.

    Returns
    -------
    dir_l, dir_c, pt_pos, pt_c, pt_att : (D, 3) and (P, 3) float64
    order : list of int
        Kernel position of each light of ``lights``.
    """
    dirs = [k for k, l in enumerate(lights) if isinstance(l, DirectionalLight)]
    pts = [k for k, l in enumerate(lights) if isinstance(l, PointLight)]
    rows = lambda ks, f: np.array([f(lights[k]) for k in ks], dtype=np.float64).reshape(-1, 3)
    order = [0] * len(lights)
    for pos, k in enumerate(dirs + pts):
        order[k] = pos
    return (rows(dirs, lambda l: l.to_light), rows(dirs, lambda l: l.color * l.intensity),
            rows(pts, lambda l: l.position), rows(pts, lambda l: l.color * l.intensity),
            rows(pts, lambda l: l.attenuation), order)


def mesh_normals(vertices, faces, uvs=None):
    """Unit face normals, smooth vertex normals and the faces that can be drawn (SPEC section 9).

    Vertex normals are the area-weighted mean of the normals of the faces around
    the vertex, with vertices welded by exact position so that UV seams do not
    crease the shading (``crease_angle=180``; see
    :func:`texfuse.geometry.smooth_normals` for smaller angles).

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
    vertices = np.ascontiguousarray(vertices, dtype=np.float64)
    faces = np.ascontiguousarray(faces, dtype=np.int64)
    uvs = None if uvs is None else np.ascontiguousarray(uvs, dtype=np.float64)
    cross, face_n, face_ok, n_bad = face_normals(vertices, faces, uvs)
    vert_n, _ = smooth_normals(vertices, faces, cross, face_n, face_ok, 180.0)
    return face_n, vert_n, face_ok, n_bad


@dataclass(eq=False)
class Scene:
    """What :func:`prepare` makes: the checked arrays, the camera and the normals shading uses.

    Attributes
    ----------
    vertices : (V, 3) float64
    faces : (F, 3) int64
    uvs : (F, 3, 2) float64
    texture : (h, w, 3) uint8
    face_n : (F, 3) float64
        Unit face normals, 0 on faces that are not drawn.
    normals : (N, 3) float64
    normal_index : (F, 3) int64
        Smooth shading interpolates ``normals[normal_index[f, k]]``.
    face_ok : (F,) bool
        Faces to draw: finite vertices and UVs, non-zero area.
    camera : Camera
    params : RenderParams
    """

    vertices: np.ndarray
    faces: np.ndarray
    uvs: np.ndarray
    texture: np.ndarray
    face_n: np.ndarray
    normals: np.ndarray
    normal_index: np.ndarray
    face_ok: np.ndarray
    camera: Camera
    params: RenderParams


def _writeable(a, dtype):
    # C-contiguous and writeable (copied only when not), so the kernels compile once
    return np.require(a, dtype, ("C", "W"))


def prepare(textured_mesh, camera=None, params: RenderParams | None = None, progress=None,
            workspace=None) -> Scene:
    """Check the mesh and the camera, and compute the normals that shading uses (step 1 of :func:`render`).

    Parameters
    ----------
    textured_mesh : TexturedMesh (or any object with vertices, faces, uvs, texture[, normals])
        Checked at every call, whatever was changed since it was made.
    camera : Camera or None
        ``None`` frames the mesh (:meth:`Camera.frame`) for the aspect of ``params.size``.
    params : RenderParams or None
        ``shading`` and ``crease_angle`` choose the normals.
    progress : progress object or None
    workspace : texfuse.geometry.Workspace or None
        Scratch buffers for the normals (the Scene is then valid until its next use).

    Returns
    -------
    Scene
    """
    scene, finish = _prepare(textured_mesh, camera, params, progress, workspace)
    finish()
    return scene


def _prepare(textured_mesh, camera, params, progress, workspace):
    """:func:`prepare` with the smooth normals still being computed, on a thread of their own.

    Rasterising needs only the face normals (which faces are drawn), so
    ``render`` rasterises while the welded vertex normals are summed: their
    serial passes (welding, the area-weighted sums) then run beside the
    parallel ones of the rasteriser instead of before them.

    Returns
    -------
    scene : Scene
        Its ``normals`` and ``normal_index`` are set by ``finish``.
    finish : callable
        Waits for the normals, sets them on the scene (or raises what computing
        them raised). It must be called, also when rasterising fails, before
        ``workspace`` is used again.
    """
    p = RenderParams() if params is None else params
    arrays = checked_arrays(textured_mesh)
    vertices, faces = _writeable(arrays["vertices"], np.float64), _writeable(arrays["faces"], np.int64)
    uvs, texture = _writeable(arrays["uvs"], np.float64), _writeable(arrays["texture"], np.uint8)
    if len(faces) == 0:
        raise TexfuseError("`textured_mesh` has no faces: nothing to render")
    check_extent(vertices, "`textured_mesh`")
    width, height = p.size
    if camera is None:
        camera = Camera.frame(vertices, aspect=width / height)
    elif not isinstance(camera, Camera):
        raise TexfuseError(f"`camera` must be a texfuse.Camera, got {type(camera).__name__}")
    with ensure(progress).stage("render: normals"):
        cross, face_n, face_ok, n_bad = face_normals(vertices, faces, uvs, workspace, check=False)
        if n_bad:
            log.warning("render: skipped %d faces with non-finite vertices or UVs", n_bad)
    own = arrays["normals"]
    smooth = None
    if p.shading == "flat":
        normals, index = face_n, faces  # not read
    elif own is not None:  # the mesh's own corner normals, made unit (0 where they cannot be)
        normals = unit_rows(own).reshape(-1, 3)
        index = np.arange(3 * len(faces), dtype=np.int64).reshape(-1, 3)
    else:
        normals = index = None
        smooth = _Background(smooth_normals, vertices, faces, cross, face_n, face_ok, p.crease_angle, workspace,
                             check=False)
    scene = Scene(vertices, faces, uvs, texture, face_n, normals, index, face_ok, camera, p)

    def finish():
        normals, index = (scene.normals, scene.normal_index) if smooth is None else smooth.result()
        scene.normals, scene.normal_index = _writeable(normals, np.float64), _writeable(index, np.int64)

    return scene, finish


class _Background:
    """``function(*args, **kwargs)`` run on a thread of its own (its kernels release the GIL)."""

    def __init__(self, function, *args, **kwargs):
        self._value = self._error = None
        self._thread = threading.Thread(target=self._run, args=(function, args, kwargs), name="texfuse-normals",
                                        daemon=True)
        self._thread.start()

    def _run(self, function, args, kwargs):
        try:
            self._value = function(*args, **kwargs)
        except BaseException as exc:  # handed to the caller of result()
            self._error = exc

    def result(self):
        """Wait for the function; its value, or raise what it raised."""
        self._thread.join()
        if self._error is not None:
            raise self._error
        return self._value


@dataclass(eq=False)
class Visibility:
    """The visibility buffers of :func:`rasterise`: the triangle at every sample and what shading needs of it.

    Attributes
    ----------
    ids : (H, W) int32
        Triangle drawn at each sample, -1 for background. Triangles below
        ``n_faces`` are mesh faces; triangle ``n_faces + k`` is the near- or
        guard-band-clipped piece k of face ``clip_face[k]``.
    plane : (T, 3, 3) float64
        Interpolation planes of the triangles (see ``setup_range``).
    n_faces : int
    clip_face : (T - F,) int64
    clip_bary : (T - F, 3, 3) float64
        Weights of each piece's corners with respect to its face's corners.
    """

    ids: np.ndarray
    plane: np.ndarray
    n_faces: int
    clip_face: np.ndarray
    clip_bary: np.ndarray

    def face_ids(self) -> np.ndarray:
        """(H, W) int64: the mesh face drawn at each pixel, -1 for background."""
        tri = self.ids.astype(np.int64)
        faces = np.concatenate([np.arange(self.n_faces), self.clip_face, [-1]])
        return faces[np.where(tri < 0, len(faces) - 1, tri)]

    def covered(self) -> int:
        """The number of samples where the object is drawn."""
        return int(np.count_nonzero(self.ids >= 0))

    def any_covered(self) -> bool:
        """Whether the object is drawn at some sample (one pass, no temporary)."""
        return self.ids.size > 0 and int(self.ids.max()) >= 0


def rasterise(vertices, faces, face_ok, camera, width, height, cull=False, workspace=None) -> Visibility:
    """Project, clip (near plane, guard band) and z-buffer the faces where ``face_ok`` (step 2 of :func:`render`).

    Parameters
    ----------
    vertices : (V, 3) float
    faces : (F, 3) int, indices in range
    face_ok : (F,) bool
        The faces to draw (they must have finite corners).
    camera : Camera
    width, height : int
        Samples (pixels x ``ssaa``).
    cull : bool
        Drop faces that are clockwise on screen.
    workspace : texfuse.geometry.Workspace or None
        Scratch buffers (the Visibility is then valid until its next use).

    Returns
    -------
    Visibility
    """
    from .geometry import _mesh_arrays, _rows_of

    vertices, faces, _ = _mesh_arrays(vertices, faces)
    face_ok = _rows_of(face_ok, len(faces), 0, "face_ok")
    if not isinstance(camera, Camera):
        raise TexfuseError(f"`camera` must be a texfuse.Camera, got {type(camera).__name__}")
    width, height = parse_size((width, height))
    check_extent(vertices, "`vertices`")
    finite = np.isfinite(vertices[faces]).all(axis=(1, 2))
    return _rasterise(_writeable(vertices, np.float64), _writeable(faces, np.int64), face_ok & finite, camera,
                      width, height, bool(cull), workspace)


def _rasterise(vertices, faces, face_ok, camera, width, height, cull, workspace) -> Visibility:
    """:func:`rasterise` of checked arrays (C-contiguous, writeable, indices in range, face_ok faces finite)."""
    from ._kernels.raster import (bin_fill_range, classify_range, clip_kernel, project_range, raster_bands,
                                  setup_count_range)

    # world -> clip space; clip w is the distance along the view axis
    mvp = camera.projection_matrix(width / height) @ camera.view_matrix()
    # guard band: NDC bounds that keep screen positions within GUARD_PIXELS of the image
    gx, gy = 1.0 + 2.0 * GUARD_PIXELS / width, 1.0 + 2.0 * GUARD_PIXELS / height
    ws = workspace
    clip_v = scratch_array(ws, "clip_v", (len(vertices), 4))
    outcode = scratch_array(ws, "outcode", len(vertices), np.int64)
    screen = scratch_array(ws, "screen", (len(vertices), 5))
    state = scratch_array(ws, "state", len(faces), np.int8)
    _in_parallel(project_range, len(vertices), vertices, mvp, camera.near, gx, gy, width, height, clip_v, outcode,
                 screen, min_chunk=16384)
    _in_parallel(classify_range, len(faces), faces, face_ok, outcode, state, min_chunk=32768)
    cross = np.flatnonzero(state == 1)
    clip_c = np.empty((7 * len(cross), 3, 4))
    clip_bary = np.empty((7 * len(cross), 3, 3))
    clip_face = np.empty(7 * len(cross), np.int64)
    # most views clip nothing: then the clipping kernel is not called (nor compiled, on a first run)
    n_clip = clip_kernel(clip_v, faces, cross, outcode, camera.near, gx, gy, clip_c, clip_bary, clip_face) \
        if len(cross) else 0
    clip_c, clip_bary, clip_face = clip_c[:n_clip], clip_bary[:n_clip], clip_face[:n_clip]

    n_tri = len(faces) + n_clip
    sxy = scratch_array(ws, "sxy", (n_tri, 3, 2))
    inv_w = scratch_array(ws, "inv_w", (n_tri, 3))
    plane = scratch_array(ws, "plane", (n_tri, 3, 3))
    bbox = scratch_array(ws, "bbox", (n_tri, 4), np.int32)  # sides are at most 16384
    ok = scratch_array(ws, "ok", n_tri, np.bool_)
    # set up the triangles, and bin them by bands of rows, in triangle order (chunks counted and filled in
    # parallel)
    n_bands = -(-height // BAND_ROWS)
    chunk = max(4096, -(-n_tri // (8 * _thread_count())))
    n_chunks = -(-n_tri // chunk)
    counts = np.empty((n_chunks, n_bands), np.int64)
    _in_parallel(setup_count_range, n_chunks, chunk, screen, faces, state, clip_c, width, height, bool(cull), sxy,
                 inv_w, plane, bbox, ok, BAND_ROWS, counts)
    per_band = counts.sum(axis=0)
    starts = np.zeros(n_bands + 1, np.int64)
    np.cumsum(per_band, out=starts[1:])
    offsets = np.ascontiguousarray(starts[:-1] + np.cumsum(counts, axis=0) - counts)
    items = scratch_array(ws, "bin_items", starts[-1], np.int64)
    _in_parallel(bin_fill_range, n_chunks, chunk, bbox, ok, BAND_ROWS, offsets, items)
    ids = scratch_array(ws, "ids", (height, width), np.int32)
    _in_parallel(raster_bands, n_bands, sxy, inv_w, bbox, starts, items, BAND_ROWS, 1.0 / camera.far, ids)
    return Visibility(ids, plane, len(faces), clip_face, clip_bary)


def shade(scene: Scene, visibility: Visibility, light_sets, return_depth=False):
    """Light and texture every pixel, once for every set of lights (step 3 of :func:`render`).

    Parameters
    ----------
    scene : Scene
        From :func:`prepare`; ``scene.params`` gives sampling, wrap, specular,
        shininess, background and ssaa.
    visibility : Visibility
        From :func:`rasterise` at ``size x ssaa``.
    light_sets : list of (lights, ambient)
        One image per entry: its lights (a list of light objects) and its
        ambient light ((3,) float). The image of one set is exactly what
        :func:`render` makes with those lights and that ambient.
    return_depth : bool

    Returns
    -------
    images : list of (H, W, 3) uint8
    depth : (H, W) float64 or None
    """
    _check_scene(scene, visibility)
    return _shade(scene, visibility, light_sets, return_depth)


def _check_scene(scene, vis) -> None:
    """A Scene and Visibility that fit together (they may have been changed since they were made)."""
    if not isinstance(scene, Scene) or not isinstance(vis, Visibility):
        raise TexfuseError("shade needs a Scene from prepare() and a Visibility from rasterise()")
    p = scene.params
    n_faces = len(scene.faces)
    checks = [
        (isinstance(p, RenderParams), "`scene.params` must be a RenderParams"),
        (scene.vertices.ndim == 2 and scene.vertices.shape[1] == 3, "`scene.vertices` must be (V, 3)"),
        (scene.faces.shape == (n_faces, 3) and (n_faces == 0 or (scene.faces.min() >= 0 and
                                                                 scene.faces.max() < len(scene.vertices))),
         "`scene.faces` must be (F, 3) indices of vertices"),
        (scene.uvs.shape == (n_faces, 3, 2) and scene.face_n.shape == (n_faces, 3), "`scene` arrays must match F"),
        (scene.texture.ndim == 3 and scene.texture.shape[2] == 3 and scene.texture.dtype == np.uint8
         and scene.texture.size > 0, "`scene.texture` must be (h, w, 3) uint8"),
        (scene.normal_index.shape == (n_faces, 3) and scene.normals.ndim == 2 and scene.normals.shape[1] == 3
         and (n_faces == 0 or p.shading == "flat" or (scene.normal_index.min() >= 0
                                                      and scene.normal_index.max() < len(scene.normals))),
         "`scene.normal_index` must index `scene.normals`"),
        (vis.n_faces == n_faces, "`visibility` was made for another mesh"),
        (vis.ids.shape == (p.size[1] * p.ssaa, p.size[0] * p.ssaa), "`visibility` was made for another size"),
        (vis.clip_face.shape == (len(vis.clip_bary),) and vis.clip_bary.shape[1:] == (3, 3)
         and (len(vis.clip_face) == 0 or (vis.clip_face.min() >= 0 and vis.clip_face.max() < n_faces)),
         "`visibility.clip_face` must index the faces"),
        (vis.plane.shape == (n_faces + len(vis.clip_face), 3, 3) and vis.ids.dtype == np.int32
         and (vis.ids.size == 0 or (vis.ids.min() >= -1 and vis.ids.max() < len(vis.plane))),
         "`visibility.ids` must index its triangles"),
    ]
    for ok, message in checks:
        if not ok:
            raise TexfuseError(message)


def _shade(scene: Scene, visibility: Visibility, light_sets, return_depth=False):
    """:func:`shade` of a Scene and Visibility that fit together."""
    from ._kernels.raster import shade_rows

    p = scene.params
    (width, height), ssaa = p.size, p.ssaa
    every = []  # the distinct light objects, in order of first use
    for lights, _ in light_sets:
        every.extend(l for l in lights if not any(l is e for e in every))
    dir_l, dir_c, pt_pos, pt_c, pt_att, order = _light_arrays(every)
    member = np.zeros((len(light_sets), len(every)), np.bool_)
    for s, (lights, _) in enumerate(light_sets):
        for light in lights:
            member[s, order[next(k for k, e in enumerate(every) if e is light)]] = True
    ambient = np.array([np.broadcast_to(np.asarray(a, np.float64), (3,)) for _, a in light_sets]).reshape(-1, 3)
    images = np.empty((len(light_sets), height, width, 3), np.uint8)
    depth = np.empty((height, width) if return_depth else (1, 1))
    # options as True (or a value) or None: constants to numba, see shade_rows
    flag = lambda on: True if on else None
    _in_parallel(shade_rows, height, visibility.ids, ssaa if ssaa > 1 else None, visibility.plane,
                 visibility.n_faces, visibility.clip_face, visibility.clip_bary, scene.vertices, scene.faces,
                 scene.uvs, scene.face_n, scene.normals, scene.normal_index, flag(p.shading == "smooth"),
                 scene.texture, flag(p.sampling == "bilinear"), flag(p.wrap == "repeat"), dir_l, dir_c, pt_pos,
                 pt_c, pt_att, float(p.specular) if p.specular > 0 else None, p.shininess, scene.camera.eye,
                 np.array(p.background), ambient, member, images, depth, flag(return_depth),
                 flag(len(light_sets) > 1))
    return list(images), (depth if return_depth else None)


def _visible(scene: Scene, progress, workspace=None) -> Visibility:
    """Rasterise a prepared scene at its sample size; warn when the object covers no pixel."""
    (width, height), ssaa = scene.params.size, scene.params.ssaa
    with progress.stage("render: rasterise"):
        vis = _rasterise(scene.vertices, scene.faces, scene.face_ok, scene.camera, width * ssaa, height * ssaa,
                         scene.params.cull_backfaces, workspace)
    if not vis.any_covered():
        log.warning("render: the object covers no pixel of the %dx%d image (it is outside the view, behind "
                    "the camera, beyond `far`, culled or has no drawable face)", width, height)
    return vis


def render(textured_mesh, camera=None, lights=(), size=(512, 512), shading="smooth", sampling="bilinear",
           wrap="clamp", ambient=0.1, specular=0.0, shininess=32, background=(0, 0, 0),
           cull_backfaces=False, ssaa=1, return_depth=False, progress=None, crease_angle=30.0):
    """Render a textured mesh under lights, on the CPU.

    Every pixel centre inside a face (edge functions, top-left fill rule) takes
    the nearest face (z-buffer); its colour is ``texel x (ambient + sum over
    lights of intensity x colour x max(0, N . L)) [+ specular]``, clamped to
    0..1, x 255 and rounded (SPEC sections 7 and 9).

    Parameters
    ----------
    textured_mesh : TexturedMesh
        Vertices (V, 3), faces (F, 3) counter-clockwise from the front, per-corner
        UVs (F, 3, 2) with origin bottom-left, texture (h, w, 3) uint8, optional
        per-corner normals (F, 3, 3). It must have at least one face and is
        checked at every call (a mesh changed after it was made is a
        TexfuseError). Faces with non-finite vertices or UVs are skipped
        (with a log note); faces with zero area draw nothing. Coordinates
        must be at most 1e150 in size.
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
        mesh's own corner normals when it has them, else the welded,
        area-weighted corner normals with ``crease_angle`` (Fig. 10b),
        interpolated and renormalised per pixel. No two-sided lighting: back
        faces keep their normal.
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
        Also return the depth image (``np.isfinite(depth).sum()`` counts the covered pixels).
    progress : progress object or None
    crease_angle : float, degrees in 0..180, default 30
        Smooth shading averages a corner's normal only over the faces whose
        normals are less than this angle from its face's own (SPEC section 12):
        a cube keeps flat faces, a sphere stays smooth. 180 is the plain
        average over the welded vertex (SPEC section 7).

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
    220 bytes per face, 160 per vertex and 4 per sample (``ssaa^2`` per
    pixel), besides the mesh and the output. A render in which the object
    covers no pixel logs a warning.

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
    p = RenderParams(size=size, shading=shading, sampling=sampling, wrap=wrap, ambient=ambient, specular=specular,
                     shininess=shininess, background=background, cull_backfaces=cull_backfaces, ssaa=ssaa,
                     crease_angle=crease_angle)
    lights = _as_lights(lights)
    progress = ensure(progress)
    (image,), depth = _render_sets(textured_mesh, camera, p, [(lights, p.ambient)], return_depth, progress)
    return (image, depth) if return_depth else image


def _render_sets(textured_mesh, camera, p: RenderParams, sets, return_depth, progress):
    """Prepare, rasterise once and shade one image per (lights, ambient) of ``sets``: (images, depth)."""
    with _shared_buffers() as ws:
        scene, finish_normals = _prepare(textured_mesh, camera, p, progress, ws)
        try:
            vis = _visible(scene, progress, ws)  # while the smooth normals are summed
        finally:
            finish_normals()
        with progress.stage("render: shade"):
            return _shade(scene, vis, sets, return_depth)


def render_per_light(textured_mesh, camera=None, lights=(), *, unlit=False, return_depth=False, **kwargs):
    """One render per light and one with all lights together (paper Fig. 11-13 e, f), rasterised once.

    Parameters
    ----------
    textured_mesh, camera, lights
        As for :func:`render`; ``camera=None`` frames the mesh once for all renders.
    unlit : bool
        Also make ``"unlit"``: the texture as it is (ambient 1, no lights).
    return_depth : bool
        Also return the depth image, as :func:`render` does
        (``np.isfinite(depth).sum()`` is the number of covered pixels).
    **kwargs
        Passed to :func:`render` (``size``, ``shading``, ``ambient``, ...).

    Returns
    -------
    images : dict of str -> (H, W, 3) uint8
        ``"unlit"`` (when asked), ``"light1"``, ``"light2"``, ... in the order
        of ``lights``, then ``"all"``; each equal to its own :func:`render`.
    depth : (H, W) float64, only with ``return_depth``
    """
    progress = ensure(kwargs.pop("progress", None))
    try:
        p = RenderParams.from_kwargs("render_per_light", **kwargs)
    except TypeError as exc:
        raise TexfuseError(f"render_per_light: {exc}") from None
    lights = _as_lights(lights)
    names = (["unlit"] if unlit else []) + [f"light{k + 1}" for k in range(len(lights))] + ["all"]
    sets = ([([], (1.0, 1.0, 1.0))] if unlit else []) + [([l], p.ambient) for l in lights] + [(lights, p.ambient)]
    images, depth = _render_sets(textured_mesh, camera, p, sets, return_depth, progress)
    images = dict(zip(names, images))
    return (images, depth) if return_depth else images
