"""texfuse.raster: hand-worked cases, the ray-cast reference, bad input."""

import numpy as np
import pytest
import skimage.data

import naive_raster as nr
from texfuse import Camera, DirectionalLight, PointLight, TexfuseError, TexturedMesh, render
from texfuse.mesh import Mesh
from texfuse.raster import mesh_normals, rasterise, parse_size, render_per_light

TEX = np.ascontiguousarray(skimage.data.astronaut()[::8, ::8])  # 64 x 64 photo


def quad(texture, z=0.0, half=1.0, reverse=False):
    """A square in the plane z facing +z (counter-clockwise from +z), UVs 0..1."""
    v = [[-half, -half, z], [half, -half, z], [half, half, z], [-half, half, z]]
    f = np.array([[0, 1, 2], [0, 2, 3]])
    uv = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    if reverse:
        f = f[:, ::-1]
    return TexturedMesh(v, f, uv[f], texture)


# a camera for which the quad z = 0, half = 1 fills the image exactly
FULL = Camera(eye=(0, 0, 1), target=(0, 0, 0), fov_y_deg=90, near=0.1, far=10)


def face_ids(mesh, camera, size, cull=False, only=None):
    ok = np.ones(len(mesh.faces), bool) if only is None else np.isin(np.arange(len(mesh.faces)), only)
    return rasterise(mesh.vertices, mesh.faces, ok, camera, size[0], size[1], cull).face_ids()


# ------------------------------------------------------------------ hand-worked
def test_pixel_centres_and_v_origin():
    # texture rows: top row red, green; bottom row blue, white (row 0 is the top)
    tex = np.array([[[255, 0, 0], [0, 255, 0]], [[0, 0, 255], [255, 255, 255]]], np.uint8)
    img = render(quad(tex), FULL, [], size=(4, 4), ambient=1.0, sampling="nearest")
    assert np.array_equal(img[:2, :2], np.broadcast_to(tex[0, 0], (2, 2, 3)))
    assert np.array_equal(img[:2, 2:], np.broadcast_to(tex[0, 1], (2, 2, 3)))
    assert np.array_equal(img[2:, :2], np.broadcast_to(tex[1, 0], (2, 2, 3)))
    assert np.array_equal(img[2:, 2:], np.broadcast_to(tex[1, 1], (2, 2, 3)))


@pytest.mark.parametrize("wrap, expected", [("clamp", [0, 64, 191, 255]), ("repeat", [64, 64, 191, 191])])
def test_bilinear_texel_centres(wrap, expected):
    # a 1 x 2 texture (black, white); pixel j samples u = (j + 0.5) / 4, texel x = 2 u - 0.5
    tex = np.array([[[0, 0, 0], [255, 255, 255]]], np.uint8)
    img = render(quad(tex), FULL, [], size=(4, 4), ambient=1.0, wrap=wrap)
    assert np.all(img[:, :, 0] == expected)


def test_lambert_directional_hand_worked():
    tex = np.full((2, 2, 3), 200, np.uint8)
    light = DirectionalLight((0, -np.sqrt(3) / 2, -0.5), color=(1, 0.5, 0), intensity=2)  # N . L = 0.5
    img = render(quad(tex), FULL, light, size=(3, 3), ambient=0.1)
    # 200 x (0.1 + 2 x colour x 0.5) = 220, 120, 20
    assert np.all(img == [220, 120, 20])
    behind = render(quad(tex), FULL, DirectionalLight((0, 0, 1)), size=(3, 3), ambient=0.1)
    assert np.all(behind == 20)  # N . L < 0: ambient only, no two-sided light


def test_point_light_specular_formula():
    tex = np.full((2, 2, 3), 100, np.uint8)
    light = PointLight((0.3, -0.2, 0.5), color=(1, 0.8, 0.6), intensity=0.9, attenuation=(1, 0.5, 0.25))
    w, h = 8, 6
    cam = Camera(eye=(0, 0, 1), target=(0, 0, 0), fov_y_deg=90, near=0.1, far=10)
    img = render(quad(tex, half=3), cam, light, size=(w, h), ambient=0.05, specular=0.7, shininess=8)
    # pixel centre (i, j) sees the point (ndc_x * aspect, ndc_y, 0) of the plane z = 0
    jj, ii = np.meshgrid(np.arange(w), np.arange(h))
    p = np.stack([(2 * (jj + 0.5) / w - 1) * w / h, 1 - 2 * (ii + 0.5) / h, np.zeros((h, w))], axis=-1)
    d = light.position - p
    dist = np.linalg.norm(d, axis=-1, keepdims=True)
    l = d / dist
    c = light.color * light.intensity / (1 + 0.5 * dist + 0.25 * dist ** 2)
    ndl = l[..., 2:3]
    v = (np.array([0, 0, 1.0]) - p)
    v /= np.linalg.norm(v, axis=-1, keepdims=True)
    hv = (l + v) / np.linalg.norm(l + v, axis=-1, keepdims=True)
    spec = 0.7 * c * np.maximum(hv[..., 2:3], 0) ** 8 * (ndl > 0)
    expected = np.floor(np.clip(100 / 255 * (0.05 + c * np.maximum(ndl, 0)) + spec, 0, 1) * 255 + 0.5)
    assert np.abs(img.astype(int) - expected).max() == 0


def test_depth_and_background():
    img, depth = render(quad(TEX, half=0.5), Camera((0, 0, 3), (0, 0, 0)), [], size=(32, 32),
                        background=(10, 20, 30), return_depth=True)
    drawn = np.isfinite(depth)
    assert 0 < drawn.sum() < 32 * 32
    assert np.allclose(depth[drawn], 3.0)
    assert np.all(img[~drawn] == [10, 20, 30])


def test_far_plane_hides_what_is_beyond():
    img = render(quad(TEX), Camera((0, 0, 3), (0, 0, 0), far=2.5), [], size=(16, 16), background=(1, 2, 3))
    assert np.all(img == [1, 2, 3])


def test_top_left_rule_draws_shared_edges_once():
    # a fan of 8 triangles around the centre; corners and the centre on pixel centres / corners
    n = 16
    ang = np.arange(8) * np.pi / 4
    rim = np.stack([np.cos(ang), np.sin(ang)], 1)
    rim /= np.abs(rim).max(axis=1, keepdims=True)  # on the square [-1, 1]^2
    v = np.concatenate([[[0.0, 0.0, 0.0]], np.c_[rim, np.zeros(8)]])
    f = np.array([[0, 1 + k, 1 + (k + 1) % 8] for k in range(8)])
    m = TexturedMesh(v, f, np.zeros((8, 3, 2)), TEX)
    coverage = sum((face_ids(m, FULL, (n, n), only=[k]) >= 0).astype(int) for k in range(8))
    assert np.all(coverage == 1)  # every pixel exactly once: no gaps, no double draws
    # the two triangles of the quad split along the diagonal, on pixel centres
    q = quad(TEX)
    a = face_ids(q, FULL, (n, n), only=[0]) >= 0
    b = face_ids(q, FULL, (n, n), only=[1]) >= 0
    assert not np.any(a & b) and np.all(a | b)


def test_backface_culling():
    front, back = quad(TEX), quad(TEX, reverse=True)
    cam = Camera((0, 0, 3), (0, 0, 0))
    assert np.any(face_ids(back, cam, (16, 16)) >= 0)
    assert np.all(face_ids(back, cam, (16, 16), cull=True) < 0)
    assert np.array_equal(face_ids(front, cam, (16, 16), cull=True) >= 0, face_ids(front, cam, (16, 16)) >= 0)


def test_ssaa_is_the_mean_of_the_samples():
    m = nr.icosphere(2, TEX)
    cam = Camera.frame(m)
    light = DirectionalLight((1, -1, -1))
    small, d_small = render(m, cam, light, size=(24, 20), ssaa=2, return_depth=True)
    big, d_big = render(m, cam, light, size=(48, 40), return_depth=True)
    mean = big.reshape(20, 2, 24, 2, 3).astype(float).mean(axis=(1, 3))
    assert np.abs(small - mean).max() <= 1.0  # each sample rounded vs the mean rounded once
    assert np.array_equal(d_small, d_big.reshape(20, 2, 24, 2).min(axis=(1, 3)))


def test_lights_as_specs():
    m = nr.icosphere(1, TEX)
    specs = ["dir:1,-1,-1", "point:0,2,3:color=1,0.5,0.5"]
    objects = [DirectionalLight((1, -1, -1)), PointLight((0, 2, 3), color=(1, 0.5, 0.5))]
    assert np.array_equal(render(m, None, specs, size=(16, 16)), render(m, None, objects, size=(16, 16)))
    assert np.array_equal(render(m, None, specs[0], size=(16, 16)), render(m, None, objects[0], size=(16, 16)))


def test_render_per_light():
    m = nr.icosphere(1, TEX)
    lights = [DirectionalLight((1, -1, -1)), PointLight((0, 2, 3), color=(1, 0.5, 0.5))]
    out = render_per_light(m, None, lights, size=(20, 16))
    assert list(out) == ["light1", "light2", "all"]
    cam = Camera.frame(m, aspect=20 / 16)
    assert np.array_equal(out["light2"], render(m, cam, lights[1:], size=(20, 16)))
    assert np.array_equal(out["all"], render(m, cam, lights, size=(20, 16)))


def test_flat_shading_is_constant_per_face():
    m = nr.icosphere(1, np.full((2, 2, 3), 180, np.uint8))
    cam = Camera.frame(m)
    img = render(m, cam, DirectionalLight((1, -1, -1)), size=(48, 48), shading="flat")
    ids = face_ids(m, cam, (48, 48))
    for f in np.unique(ids[ids >= 0]):
        assert len(np.unique(img[ids == f], axis=0)) == 1


# ---------------------------------------------------------------- the reference
LIGHTS = [DirectionalLight((1, -1, -1)), DirectionalLight((-1, -0.3, -0.5), color=(0.5, 0.6, 1), intensity=0.5),
          PointLight((0.5, 2, 2.5), color=(1, 0.8, 0.6), intensity=0.6)]


def scenes():
    yield "sphere", nr.icosphere(2, TEX), Camera.frame(nr.icosphere(2, TEX), aspect=48 / 40), "repeat"
    t = nr.torus(TEX, sections=16, tube=8)
    yield "torus", t, Camera.frame(t, direction=(0.3, 1.0, 1.0), aspect=48 / 40), "repeat"
    p = nr.plane(TEX, n=3, uv_scale=1.3)
    yield "plane", p, Camera.frame(p, direction=(0.2, 1.0, 0.8), aspect=48 / 40), "clamp"
    # a big ground plane running behind the camera: faces cross the near plane
    g = nr.plane(TEX, n=4, size=20.0, y=-1.0, uv_scale=4.0)
    yield "ground", g, Camera((0, 0, 0), (0, -0.4, -1), near=0.5, far=50), "repeat"
    # a huge ground plane: faces reach far beyond the guard band and are clipped to it
    h = nr.plane(TEX, n=2, size=2e4, y=-1.0, uv_scale=2000.0)
    yield "huge", h, Camera((0, 0, 0), (0, -0.3, -1), near=0.01, far=1e5), "repeat"
    # inside a sphere: every pixel sees the inner side, many faces clipped
    s = nr.icosphere(2, TEX, radius=1.0)
    yield "inside", s, Camera((0.1, 0.0, 0.2), (0, 0, -1), near=0.05, far=5, fov_y_deg=100), "repeat"


@pytest.mark.parametrize("shading, crease", [("flat", 30), ("smooth", 180), ("smooth", 30), ("smooth", 50)])
@pytest.mark.parametrize("sampling", ["nearest", "bilinear"])
def test_matches_ray_cast_reference(shading, crease, sampling):
    size = (48, 40)
    for name, mesh, cam, wrap in scenes():
        kw = dict(shading=shading, sampling=sampling, wrap=wrap, specular=0.4, ambient=0.15, crease_angle=crease)
        img, depth = render(mesh, cam, LIGHTS, size=size, return_depth=True, **kw)
        ref, ref_depth, ref_face = nr.naive_render(mesh, cam, LIGHTS, size, **kw)
        ids = face_ids(mesh, cam, size)
        # coverage: the same pixels, up to pixel centres exactly on an edge
        assert np.mean(np.isfinite(depth) != np.isfinite(ref_depth)) < 0.01, name
        assert np.array_equal(ids >= 0, np.isfinite(depth)), name
        same = (ids == ref_face) & (ids >= 0)
        assert same.sum() > 0.97 * (ids >= 0).sum(), name
        assert np.allclose(depth[same], ref_depth[same], rtol=1e-9, atol=1e-9), name
        diff = np.abs(img.astype(int) - ref)[same]
        assert diff.max() <= 1, (name, diff.max())  # float rounding at .5 only
        assert np.all(img[ids < 0] == 0), name
    if shading == "smooth":
        assert (ids >= 0).all()  # the inside scene covers the whole image


def test_clip_kernel_pieces():
    from texfuse._kernels.raster import clip_kernel

    # one face with corner 0 behind the near plane (w = 0.5 < near = 1) and corner 2 far right
    clip_v = np.array([[0, 0, 0, 0.5], [1, 0, 0, 2], [1e6, 1, 0, 3]], float)
    outcode = np.array([1, 0, 2])  # behind the near plane; beyond +x guard
    out_c, out_b, out_f = np.empty((7, 3, 4)), np.empty((7, 3, 3)), np.empty(7, np.int64)
    n = clip_kernel(clip_v, np.array([[0, 1, 2]]), np.array([0]), outcode, 1.0, 10.0, 10.0, out_c, out_b, out_f)
    assert n >= 1 and np.all(out_f[:n] == 0)
    assert np.allclose(out_b[:n].sum(axis=2), 1) and np.all(out_b[:n] >= -1e-12)
    assert np.allclose(out_b[:n] @ clip_v, out_c[:n])  # corners are the weighted face corners
    assert np.all(out_c[:n, :, 3] >= 1 - 1e-12) and np.all(out_c[:n, :, 0] <= 10 * out_c[:n, :, 3] + 1e-9)


def test_inside_sphere_culled_is_empty():
    s = nr.icosphere(2, TEX)
    cam = Camera((0.1, 0.0, 0.2), (0, 0, -1), near=0.05, far=5)
    assert np.all(render(s, cam, [], size=(16, 16), cull_backfaces=True, background=(5, 5, 5)) == 5)


def test_near_plane_clipping_keeps_crossing_faces():
    g = nr.plane(TEX, n=1, size=20.0, y=-1.0)  # two faces, both cross the near plane
    cam = Camera((0, 0, 0), (0, -0.4, -1), near=0.5, far=50)
    ids = face_ids(g, cam, (32, 32))
    assert (ids[-1] >= 0).all()  # the bottom row sees the ground just beyond the near plane
    _, depth = render(g, cam, [], size=(32, 32), return_depth=True)
    assert np.nanmin(np.where(np.isfinite(depth), depth, np.nan)) >= 0.5


def test_clip_kernel_is_called_only_when_some_face_needs_clipping(monkeypatch):
    import texfuse._kernels.raster as K

    calls = []
    kernel = K.clip_kernel
    monkeypatch.setattr(K, "clip_kernel", lambda *a: calls.append(len(a[2])) or kernel(*a))
    face_ids(quad(TEX), FULL, (8, 8))  # wholly inside the view: nothing to clip, nothing to compile
    assert calls == []
    g = nr.plane(TEX, n=1, size=20.0, y=-1.0)
    face_ids(g, Camera((0, 0, 0), (0, -0.4, -1), near=0.5, far=50), (8, 8))  # both faces cross the near plane
    assert calls == [2]


def test_threads_do_not_change_the_image():
    import numba

    m = nr.torus(TEX, sections=24, tube=12)
    cam = Camera.frame(m)
    before = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = render(m, cam, LIGHTS, size=(64, 300), specular=0.3, return_depth=True)
    finally:
        numba.set_num_threads(before)
    many = render(m, cam, LIGHTS, size=(64, 300), specular=0.3, return_depth=True)
    assert np.array_equal(one[0], many[0]) and np.array_equal(one[1], many[1])


# --------------------------------------------------------------- normals, weld
def test_mesh_normals_match_numpy_and_weld():
    rng = np.random.default_rng(0)
    v = np.round(rng.normal(size=(30, 3)), 1)
    v = np.concatenate([v, v[:10]])  # duplicated positions must share a normal
    v[5, 0] = -0.0
    v[35, 0] = 0.0  # -0.0 and 0.0 weld
    f = rng.integers(0, 40, size=(60, 3))
    face_n, vert_n, ok, n_bad = mesh_normals(v, f)
    ref_f, ref_v = nr.naive_normals(v, f)
    assert np.array_equal(ok, np.any(ref_f != 0, axis=1)) and n_bad == 0
    assert np.allclose(face_n, ref_f) and np.allclose(vert_n, ref_v)
    assert np.allclose(vert_n[:10], vert_n[30:])


def test_drawable_faces():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [np.nan, 0, 0], [2, 0, 0]])
    f = np.array([[0, 1, 2], [0, 1, 3], [0, 1, 4], [2, 1, 0]])  # ok, NaN vertex, zero area, ok
    uvs = np.zeros((4, 3, 2))
    uvs[3, 1, 0] = np.inf  # non-finite UV
    _, _, ok, n_bad = mesh_normals(v, f, uvs)
    assert ok.tolist() == [True, False, False, False] and n_bad == 2


def test_mesh_normals_hand_worked():
    # two faces meeting at a right angle along the x axis: areas 1 and 2
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 2, 0], [0, 0, 1.0]])
    f = np.array([[0, 1, 2], [0, 3, 1]])  # normals +z (area 1) and +y (area 0.5)
    face_n, vert_n, _, _ = mesh_normals(v, f)
    assert np.allclose(face_n, [[0, 0, 1], [0, 1, 0]])
    assert np.allclose(vert_n[0], np.array([0, 1, 2]) / np.sqrt(5))  # area-weighted
    assert np.allclose(vert_n[2], [0, 0, 1])


# ------------------------------------------------------------------ bad input
def test_empty_mesh_is_an_error():
    m = TexturedMesh(np.zeros((0, 3)), np.zeros((0, 3), int), np.zeros((0, 3, 2)), TEX)
    with pytest.raises(TexfuseError, match="no faces"):
        render(m, FULL, [])


def test_non_finite_vertices_skip_their_faces():
    m = nr.icosphere(2, TEX)
    cam = Camera.frame(m)
    v = m.vertices.copy()
    bad = np.any(m.faces == 7, axis=1)
    v[7] = np.nan
    broken = TexturedMesh(v, m.faces, m.uvs, TEX)
    kept = TexturedMesh(m.vertices, m.faces[~bad], m.uvs[~bad], TEX)
    assert np.array_equal(render(broken, cam, LIGHTS, size=(32, 32), shading="flat"),
                          render(kept, cam, LIGHTS, size=(32, 32), shading="flat"))


def test_zero_area_faces_draw_nothing():
    v = np.array([[0, 0, 0], [1, 1, 0], [2, 2, 0], [0, 0, 0.0]])
    f = np.array([[0, 1, 2], [0, 3, 1], [1, 1, 1]])
    m = TexturedMesh(v, f, np.zeros((3, 3, 2)), TEX)
    img = render(m, Camera((1, 1, 5), (1, 1, 0)), [], size=(16, 16), background=(9, 9, 9))
    assert np.all(img == 9)


@pytest.mark.parametrize("kwargs, match", [
    (dict(size=(0, 10)), "size"), (dict(size=(20000, 10)), "size"), (dict(size="abc"), "size"),
    (dict(size=(10.5, 10)), "size"), (dict(ssaa=0), "ssaa"), (dict(ssaa=17), "ssaa"),
    (dict(size=(9000, 10), ssaa=2), "ssaa"), (dict(shading="phong"), "shading"),
    (dict(sampling="cubic"), "sampling"), (dict(wrap="mirror"), "wrap"), (dict(ambient=-1), "ambient"),
    (dict(background=(0, 0, 300)), "background"), (dict(specular=np.nan), "specular"),
    (dict(shininess=0), "shininess"), (dict(lights=[3]), "lights"), (dict(lights=5), "lights"),
    (dict(lights="sun:1,1,1"), "unknown kind"),
    (dict(camera="front"), "camera"),
])
def test_bad_parameters(kwargs, match):
    args = dict(camera=FULL, lights=[])
    args.update(kwargs)
    with pytest.raises(TexfuseError, match=match):
        render(quad(TEX), **args)


def test_untextured_mesh_is_an_error():
    with pytest.raises(TexfuseError, match="uvs"):
        render(Mesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]]), FULL, [])


def test_parse_size():
    assert parse_size("1024x768") == (1024, 768)
    assert parse_size(64) == (64, 64)
    assert parse_size((3, 5)) == (3, 5)
    with pytest.raises(TexfuseError):
        parse_size("16385x2")


def test_inputs_not_modified():
    m = nr.icosphere(2, TEX)
    before = [a.copy() for a in (m.vertices, m.faces, m.uvs, m.texture)]
    cam = Camera.frame(m)
    eye = cam.eye.copy()
    render(m, cam, LIGHTS, size=(16, 16), ssaa=2, specular=0.5)
    for a, b in zip(before, (m.vertices, m.faces, m.uvs, m.texture)):
        assert np.array_equal(a, b)
    assert np.array_equal(cam.eye, eye)


def test_read_only_inputs_are_accepted():
    m = nr.icosphere(1, TEX)
    for a in (m.vertices, m.faces, m.uvs, m.texture):
        a.flags.writeable = False
    assert render(m, None, LIGHTS, size=(8, 8)).shape == (8, 8, 3)


# ----------------------------------------------------------------- crease angle
def _cube_mesh(texture):
    from texfuse.mesh import primitive

    c = primitive("cube")
    return TexturedMesh(c.vertices, c.faces, c.vertices[c.faces][:, :, :2] * 0.5 + 0.5, texture)


def test_crease_angle_keeps_a_cube_flat_and_a_sphere_smooth():
    grey = np.full((2, 2, 3), 180, np.uint8)
    cube = _cube_mesh(grey)
    cam = Camera.frame(cube, direction=(0.7, 1.0, 1.3))
    light = DirectionalLight((1, -1, -1))
    smooth = render(cube, cam, light, size=(64, 64))  # default crease 30
    flat = render(cube, cam, light, size=(64, 64), shading="flat")
    assert np.array_equal(smooth, flat)
    averaged = render(cube, cam, light, size=(64, 64), crease_angle=180)
    ids = face_ids(cube, cam, (64, 64))
    shades = [len(np.unique(averaged[ids == f], axis=0)) for f in np.unique(ids[ids >= 0])]
    assert max(shades) > 5  # the plain average puts a gradient across every face
    sphere = nr.icosphere(3, grey)
    cam = Camera.frame(sphere)
    # every pair of faces at a vertex is within 30 degrees: the same sums in the same order
    assert np.array_equal(render(sphere, cam, light, size=(48, 48)),
                          render(sphere, cam, light, size=(48, 48), crease_angle=180))
    assert not np.array_equal(render(sphere, cam, light, size=(48, 48), crease_angle=5),
                              render(sphere, cam, light, size=(48, 48)))


def test_crease_normals_hand_worked():
    from texfuse.geometry import corner_normals

    # a hinge: faces 0 and 1 flat in z = 0 (normal +z), face 2 folded up by 90 degrees (normal +y)
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [0, 0, 1.0]])
    f = np.array([[0, 1, 2], [1, 3, 2], [0, 4, 1]])
    n30, ok = corner_normals(v, f, "smooth", 30.0)
    assert ok.all()
    assert np.allclose(n30[0], [0, 0, 1]) and np.allclose(n30[1], [0, 0, 1])
    assert np.allclose(n30[2], [0, 1, 0])
    n180, _ = corner_normals(v, f, "smooth", 180.0)
    # vertex 0 at 180: faces 0 (cross (0, 0, 1)) and 2 (cross (0, 1, 0)), equal areas
    assert np.allclose(n180[0, 0], np.array([0, 1, 1]) / np.sqrt(2))
    assert np.allclose(n180[1, 1], [0, 0, 1])  # vertex 3 has face 1 only
    n0, _ = corner_normals(v, f, "smooth", 0.0)
    assert np.allclose(n0, corner_normals(v, f, "flat")[0])
    assert np.allclose(n30, nr.naive_corner_normals(v, f, 30.0))


# ------------------------------------------------------------- faults (issue 8)
def test_mesh_changed_after_it_was_made_is_an_error_not_a_crash():
    m = nr.icosphere(1, TEX)
    broken = TexturedMesh(m.vertices, m.faces.copy(), m.uvs, m.texture)
    broken.faces[0, 0] = 10**9
    with pytest.raises(TexfuseError, match="out of range"):
        render(broken, None, LIGHTS, size=(8, 8))
    broken = TexturedMesh(m.vertices, m.faces, m.uvs, m.texture)
    broken.vertices = broken.vertices[:, :2]
    with pytest.raises(TexfuseError, match=r"vertices.*\(V, 3\)"):
        render(broken, None, LIGHTS, size=(8, 8))
    for field, value, match in (("uvs", np.zeros((3, 3, 2)), "uvs"), ("texture", np.zeros((2, 2, 5)), "texture"),
                                ("faces", np.zeros((4, 2), int), "faces"), ("normals", np.zeros(3), "normals"),
                                ("faces", m.faces - 1, "out of range"), ("texture", "red", "texture")):
        broken = TexturedMesh(m.vertices, m.faces, m.uvs, m.texture)
        setattr(broken, field, value)
        with pytest.raises(TexfuseError, match=match):
            render(broken, None, [], size=(8, 8))
        with pytest.raises(TexfuseError, match=match):
            render_per_light(broken, None, LIGHTS, size=(8, 8))
    # a texture changed to uint16 is read as 16-bit, as at construction
    changed = TexturedMesh(m.vertices, m.faces, m.uvs, m.texture)
    changed.texture = m.texture.astype(np.uint16) * 257
    assert np.array_equal(render(changed, None, LIGHTS, size=(16, 16)), render(m, None, LIGHTS, size=(16, 16)))


@pytest.mark.parametrize("offset, scale", [(1e8, 1.0), (0.0, 1e-8), (0.0, 1e-10), (1e-9, 1e-10), (3e5, 1e-6)])
def test_far_away_and_tiny_meshes_render_like_a_unit_one(offset, scale):
    unit = nr.icosphere(2, TEX)
    moved = TexturedMesh(unit.vertices * scale + [offset, 0, 0], unit.faces, unit.uvs, TEX)
    img, depth = render(moved, None, LIGHTS[:2], size=(48, 48), return_depth=True)
    ref, ref_depth = render(unit, None, LIGHTS[:2], size=(48, 48), return_depth=True)
    assert np.isfinite(depth).sum() == pytest.approx(np.isfinite(ref_depth).sum(), rel=0.02)
    same = np.isfinite(depth) & np.isfinite(ref_depth)
    assert np.mean(np.abs(img.astype(int) - ref.astype(int))[same].max(axis=1) <= 2) > 0.97


def test_huge_coordinates_are_named():
    m = nr.icosphere(1, TEX)
    huge = TexturedMesh(m.vertices * 1e300, m.faces, m.uvs, TEX)
    with pytest.raises(TexfuseError, match=r"`textured_mesh`'s coordinates are too large to render.*1e\+300"):
        render(huge, None, LIGHTS, size=(8, 8))
    with pytest.raises(TexfuseError, match="too large to render"):
        render(huge, FULL, LIGHTS, size=(8, 8))
    with pytest.raises(TexfuseError, match="too large to render"):
        Camera.frame(huge)


def test_a_render_that_covers_no_pixel_warns(caplog):
    behind = quad(TEX, z=5.0)  # behind the camera at z = 1 looking down -z
    with caplog.at_level("WARNING", logger="texfuse"):
        img, depth = render(behind, FULL, [], size=(8, 8), return_depth=True)
    assert not np.isfinite(depth).any()
    assert any("covers no pixel" in r.getMessage() for r in caplog.records)
    caplog.clear()
    with caplog.at_level("WARNING", logger="texfuse"):
        render(quad(TEX), FULL, [], size=(8, 8))
    assert not caplog.records


def test_render_in_a_forked_child_after_the_parent_rendered():
    import multiprocessing as mp

    m = nr.icosphere(2, TEX)
    parent = render(m, None, LIGHTS, size=(64, 64))  # the parent's thread pool now exists
    ctx = mp.get_context("fork")
    queue = ctx.Queue()

    def child():
        queue.put(render(m, None, LIGHTS, size=(64, 64)).tobytes())

    proc = ctx.Process(target=child)
    proc.start()
    proc.join(timeout=120)
    if proc.is_alive():
        proc.kill()
        pytest.fail("the forked child hung rendering")
    assert proc.exitcode == 0
    assert queue.get(timeout=10) == parent.tobytes()


# ----------------------------------------------------------- the three steps
def test_render_per_light_rasterises_once_and_matches_render(monkeypatch):
    import texfuse.raster as raster

    m = nr.icosphere(2, TEX)
    calls = []
    real = raster._rasterise
    monkeypatch.setattr(raster, "_rasterise", lambda *a, **k: calls.append(1) or real(*a, **k))
    kw = dict(size=(40, 32), specular=0.3, ssaa=2, ambient=(0.1, 0.2, 0.05))
    out = render_per_light(m, None, LIGHTS, unlit=True, **kw)
    assert len(calls) == 1
    assert list(out) == ["unlit", "light1", "light2", "light3", "all"]
    cam = Camera.frame(m, aspect=40 / 32)
    for k, light in enumerate(LIGHTS):
        assert np.array_equal(out[f"light{k + 1}"], render(m, cam, [light], **kw))
    assert np.array_equal(out["all"], render(m, cam, LIGHTS, **kw))
    assert np.array_equal(out["unlit"], render(m, cam, [], **dict(kw, ambient=1.0, specular=0.0)))
    images, depth = render_per_light(m, None, LIGHTS, return_depth=True, **kw)
    assert np.array_equal(depth, render(m, cam, LIGHTS, return_depth=True, **kw)[1])
    assert np.array_equal(images["all"], out["all"])


def test_the_steps_by_hand():
    from texfuse.params import RenderParams
    from texfuse.raster import prepare, shade

    m = nr.icosphere(2, TEX)
    p = RenderParams(size=(32, 24), shading="flat")
    scene = prepare(m, None, p)
    vis = rasterise(scene.vertices, scene.faces, scene.face_ok, scene.camera, 32, 24)
    assert vis.ids.shape == (24, 32) and vis.covered() == np.count_nonzero(vis.ids >= 0) > 0
    (img,), depth = shade(scene, vis, [(LIGHTS, p.ambient)], return_depth=True)
    assert np.array_equal(img, render(m, scene.camera, LIGHTS, size=(32, 24), shading="flat"))
    assert np.array_equal(np.isfinite(depth), vis.ids >= 0)
    # the steps check what they are given, so a changed scene is an error, not a crash
    vis.ids[0, 0] = 10**6
    with pytest.raises(TexfuseError, match="ids"):
        shade(scene, vis, [(LIGHTS, p.ambient)])
    scene.faces = scene.faces[:, :2]
    with pytest.raises(TexfuseError, match="faces"):
        shade(scene, vis, [(LIGHTS, p.ambient)])
    with pytest.raises(TexfuseError, match="out of range"):
        rasterise(m.vertices, m.faces + 1000, np.ones(len(m.faces), bool), scene.camera, 32, 24)
    with pytest.raises(TexfuseError, match="face_ok"):
        rasterise(m.vertices, m.faces, np.ones(3, bool), scene.camera, 32, 24)


def test_own_normals_shade_smooth():
    m = quad(np.full((2, 2, 3), 200, np.uint8))
    tilted = np.zeros((2, 3, 3))
    tilted[...] = [0, np.sqrt(3) / 2, 0.5]  # every corner's normal 60 degrees from +z, toward +y
    own = TexturedMesh(m.vertices, m.faces, m.uvs, m.texture, normals=tilted * 3.0)
    light = DirectionalLight((0, 0, -1))  # L = +z: N . L = 0.5
    assert np.all(render(own, FULL, light, size=(4, 4), ambient=0.0) == 100)
    assert np.all(render(own, FULL, light, size=(4, 4), ambient=0.0, shading="flat") == 200)


def test_kept_buffers_do_not_leak_between_calls():
    from texfuse.raster import release_buffers

    big, small = nr.torus(TEX, sections=40, tube=20), nr.icosphere(1, TEX)
    first = render(big, None, LIGHTS, size=(64, 48), return_depth=True)
    render(small, None, LIGHTS, size=(96, 80), ssaa=2)
    again = render(big, None, LIGHTS, size=(64, 48), return_depth=True)
    release_buffers()
    fresh = render(big, None, LIGHTS, size=(64, 48), return_depth=True)
    for a, b, c in zip(first, again, fresh):
        assert np.array_equal(a, b) and np.array_equal(a, c)


def test_renders_at_once_from_several_threads():
    """The smooth normals are summed on a thread of their own while the faces are rasterised: renders from
    several threads at once (one on the kept buffers, the others on their own) equal the serial ones."""
    from concurrent.futures import ThreadPoolExecutor

    from texfuse import primitive
    from texfuse.geometry import face_normals, smooth_normals
    from texfuse.params import RenderParams
    from texfuse.raster import prepare

    c = primitive("cube")
    cube = TexturedMesh(c.vertices, c.faces, np.zeros((12, 3, 2)), TEX)  # creased: rows of its own at every corner
    jobs = [(m, a) for m in (nr.torus(TEX, sections=40, tube=20), cube, nr.icosphere(2, TEX)) for a in (30, 180)]
    serial = [render(m, None, LIGHTS, size=(48, 40), crease_angle=a) for m, a in jobs]
    with ThreadPoolExecutor(4) as pool:
        for _ in range(3):
            together = list(pool.map(lambda j: render(j[0], None, LIGHTS, size=(48, 40), crease_angle=j[1]), jobs))
            assert all(np.array_equal(a, b) for a, b in zip(serial, together))
    # prepare() waits for them: its normals are smooth_normals'
    scene = prepare(cube, None, RenderParams(crease_angle=30))
    cross, face_n, face_ok, _ = face_normals(cube.vertices, cube.faces)
    normals, index = smooth_normals(cube.vertices, cube.faces, cross, face_n, face_ok, 30)
    assert np.array_equal(scene.normals, normals) and np.array_equal(scene.normal_index, index)
