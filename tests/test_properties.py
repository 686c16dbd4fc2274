"""Property-based tests over the public API (issue 8, item 5): whatever comes in, only TexfuseError
(or TypeError) comes out: never a crash, a hang, a numba error or another exception.

The example count is bounded (``HYPOTHESIS_PROFILE=ci`` in CI, see conftest.py); every test
runs in this process, so a segfault fails the whole run loudly.
"""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import texfuse
from texfuse import Camera, TexfuseError, TexturedMesh, render
from texfuse.export import export_glb, export_obj
from texfuse.geometry import usable_faces
from texfuse.raster import render_per_light

ALLOWED = (TexfuseError, TypeError)

DTYPES = st.sampled_from([np.uint8, np.uint16, np.int16, np.int64, np.float32, np.float64, np.bool_])
SMALL = st.integers(0, 6)


def _arrays(max_dims=4):
    shapes = st.lists(SMALL, min_size=0, max_size=max_dims).map(tuple)
    return st.builds(lambda dt, shape, seed, special: _fill(dt, shape, seed, special),
                     DTYPES, shapes, st.integers(0, 2**32 - 1), st.sampled_from([None, np.nan, np.inf, -1, 1e300]))


def _fill(dtype, shape, seed, special):
    rng = np.random.default_rng(seed)
    if np.issubdtype(dtype, np.floating):
        a = rng.random(shape).astype(dtype)
        if special is not None and a.size:
            a.flat[rng.integers(a.size)] = special
        return a
    if dtype == np.bool_:
        return rng.random(shape) > 0.5
    info = np.iinfo(dtype)
    return rng.integers(max(info.min, -300), min(info.max, 70000), shape, endpoint=True).astype(dtype)


def _only_allowed(fn, *args, **kwargs):
    try:
        fn(*args, **kwargs)
    except ALLOWED:
        pass


quick = settings(suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large], deadline=None)
meshes = settings(deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])


@quick
@given(_arrays(), st.booleans())
def test_to_gray(image, with_out):
    out = np.empty(image.shape[:2]) if with_out and image.ndim >= 2 else None
    _only_allowed(texfuse.to_gray, image, out=out)


@quick
@given(st.lists(_arrays(), min_size=0, max_size=3))
def test_fuse_any_images(images):
    _only_allowed(texfuse.fuse, images, min_region=0)


@quick
@given(st.integers(1, 12), st.integers(1, 12), st.integers(2, 3), st.integers(0, 2**32 - 1),
       st.sampled_from(["scan", "max", "min", "mean"]), st.sampled_from(["arrows", "marker"]))
def test_fuse_valid_images_always_work(h, w, k, seed, rule, method):
    rng = np.random.default_rng(seed)
    images = [rng.integers(0, 256, (h, w, 3), dtype=np.uint8) for _ in range(k)]
    r = texfuse.fuse(images, pixel_rule=rule, seg_method=method, min_region=0)
    assert r.fused.shape == (h, w, 3) and r.labels.min() == 0 and r.labels.max() == r.count - 1
    k_map = r.choice[r.labels]
    for j in range(k):  # every region comes from its chosen input
        assert np.array_equal(r.fused[k_map == j], images[j][k_map == j])


@quick
@given(_arrays(3), st.sampled_from(["arrows", "marker"]), st.integers(-2, 30))
def test_segment(gray, method, levels):
    _only_allowed(texfuse.segment, gray, method=method, levels=levels)


@quick
@given(_arrays(3), _arrays(3), st.integers(-1, 300))
def test_glcm_features(gray, labels, levels):
    _only_allowed(texfuse.glcm_features, gray, labels, levels=levels)


@quick
@given(st.integers(2, 9), st.integers(2, 9), st.integers(0, 2**32 - 1))
def test_glcm_features_with_any_labels(h, w, seed):
    rng = np.random.default_rng(seed)
    g = rng.integers(0, 256, (h, w), dtype=np.uint8)
    labels = rng.integers(-2, 5, (h, w))
    _only_allowed(texfuse.glcm_features, g, labels)


def _mesh(seed, n_v=6, n_f=6):
    rng = np.random.default_rng(seed)
    v = rng.random((n_v, 3))
    f = rng.integers(0, n_v, (n_f, 3))
    return v, f


MUTATIONS = st.sampled_from(["none", "face out of range", "negative face", "2d vertices", "nan vertex",
                             "inf vertex", "huge vertex", "uv shape", "nan uv", "texture shape", "float faces",
                             "texture uint16", "empty faces", "texture empty"])


def _mutate(tm, how, rng):
    if how == "face out of range":
        tm.faces[0, 0] = 10**9
    elif how == "negative face":
        tm.faces[0, 1] = -5
    elif how == "2d vertices":
        tm.vertices = tm.vertices[:, :2]
    elif how == "nan vertex":
        tm.vertices[0, 0] = np.nan
    elif how == "inf vertex":
        tm.vertices[1, 2] = np.inf
    elif how == "huge vertex":
        tm.vertices[2] = 1e300
    elif how == "uv shape":
        tm.uvs = tm.uvs[:, :2]
    elif how == "nan uv":
        tm.uvs[0, 0, 0] = np.nan
    elif how == "texture shape":
        tm.texture = tm.texture[:, :, :2]
    elif how == "float faces":
        tm.faces = tm.faces.astype(np.float64) + 0.5
    elif how == "texture uint16":
        tm.texture = tm.texture.astype(np.uint16) * 257
    elif how == "empty faces":
        tm.faces = tm.faces[:0]
    elif how == "texture empty":
        tm.texture = tm.texture[:0]
    return tm


@quick
@given(st.integers(0, 2**32 - 1), MUTATIONS, st.sampled_from(["segments", "uv"]),
       st.sampled_from(["planar", "triangles"]))
def test_map_texture_mutated_meshes(seed, how, mapping, charts):
    rng = np.random.default_rng(seed)
    v, f = _mesh(seed, 8, 10)
    mesh = texfuse.Mesh(v, f, uvs=rng.random((len(f), 3, 2)))
    mesh = _mutate(mesh, how, rng) if how not in ("texture shape", "texture uint16", "texture empty") else mesh
    images = [rng.integers(0, 256, (12, 12, 3), dtype=np.uint8) for _ in range(2)]
    result = texfuse.fuse(images, min_region=0)
    _only_allowed(texfuse.map_texture, mesh, result, mapping=mapping, charts=charts)


@quick
@given(st.lists(_arrays(3), min_size=1, max_size=3), _arrays(3))
def test_fusion_metrics(sources, fused):
    _only_allowed(texfuse.fusion_metrics, sources, fused)


@quick
@given(st.sampled_from(["sphere", "torus", "cube", "plane", "cylinder", "cone"]),
       st.dictionaries(st.sampled_from(["radius", "subdivisions", "size", "segments", "sections", "height",
                                        "major_sections", "minor_sections", "major_radius", "depth"]),
                       st.one_of(st.integers(-3, 10**7), st.floats(allow_nan=True), st.text(max_size=3)),
                       max_size=3))
def test_primitive(name, size):
    _only_allowed(texfuse.primitive, name, **size)


@quick
@given(st.binary(max_size=300), st.sampled_from([".png", ".jpg", ".tif", ".bmp", ".gif"]))
def test_load_images_of_random_bytes(tmp_path_factory, data, suffix):
    folder = tmp_path_factory.mktemp("bytes")
    p = folder / f"x{suffix}"
    p.write_bytes(data)
    _only_allowed(texfuse.load_images, [p], allow_single=True)


@quick
@given(st.text(max_size=200), st.sampled_from([".obj", ".ply", ".stl", ".off", ".gltf"]))
def test_load_mesh_of_random_text(tmp_path_factory, text, suffix):
    folder = tmp_path_factory.mktemp("meshes")
    p = folder / f"m{suffix}"
    p.write_text(text)
    _only_allowed(texfuse.load_mesh, p)


@pytest.mark.parametrize("spec", ["dir:1,2", "point:nan,0,0", "dir:0,0,0", "dir:1,1,1:intensity=-1", "x",
                                  "dir:1,1,1:color=-1,0,0", "point:1e400,0,0"])
def test_light_specs(spec):
    with pytest.raises(TexfuseError, match="light|`"):
        texfuse.render(texfuse.TexturedMesh(*_mesh(0), np.zeros((6, 3, 2)), np.zeros((2, 2, 3), np.uint8)),
                       None, [spec], size=8)


# ---------------------------------------------------------------- meshes changed after they were made

numbers = st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=64),
                    st.sampled_from([0.0, 1e-300, -1e300, 1e8, np.nan, np.inf]))


def _base():
    v = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0.2]], float)
    f = np.array([[0, 1, 2], [0, 2, 3]])
    uv = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)[f]
    return TexturedMesh(v, f, uv, np.full((2, 2, 3), 128, np.uint8))


@st.composite
def mutated(draw):
    m = _base()
    field = draw(st.sampled_from(["vertices", "faces", "uvs", "texture", "normals", "value"]))
    if field == "value":  # one entry of an array changed in place
        name = draw(st.sampled_from(["vertices", "uvs"]))
        a = getattr(m, name)
        a.reshape(-1)[draw(st.integers(0, a.size - 1))] = draw(numbers)
    elif field == "faces":
        m.faces = draw(st.one_of(
            st.just(m.faces.copy()).map(lambda f: (f.__setitem__((0, 0), 10**9), f)[1]),
            st.just(m.faces.copy()).map(lambda f: (f.__setitem__((1, 2), -5), f)[1]),
            st.just(m.faces[:, :2]), st.just(m.faces.astype(np.float64) + 0.5), st.just(np.zeros((0, 3), int)),
            st.just(m.faces.astype(np.uint64)), st.just("faces")))
    else:
        shape = draw(st.lists(st.integers(0, 4), min_size=0, max_size=4))
        dtype = draw(st.sampled_from([np.float64, np.float32, np.int16, np.uint16, np.uint8, bool, object]))
        try:
            value = np.zeros(shape, dtype) if dtype is not object else np.array([None] * int(np.prod(shape)))
        except (ValueError, TypeError):
            value = None
        setattr(m, field, value)
    return m


def _only_texfuse_errors(call):
    try:
        call()
    except TexfuseError as exc:
        assert "\n" not in str(exc)


@meshes
@given(mutated())
def test_render_of_a_mutated_mesh(mesh):
    _only_texfuse_errors(lambda: render(mesh, None, ["dir:1,-1,-1"], size=(12, 10), ssaa=2, specular=0.2))
    _only_texfuse_errors(lambda: render(mesh, Camera((0, 0, 3), (0, 0, 0)), [], size=(8, 8), shading="flat"))
    _only_texfuse_errors(lambda: render_per_light(mesh, None, ["dir:1,-1,-1", "point:0,1,2"], size=(8, 8)))


@meshes
@given(mutated())
def test_export_of_a_mutated_mesh(tmp_path, mesh):
    _only_texfuse_errors(lambda: export_glb(mesh, tmp_path / "m.glb"))
    _only_texfuse_errors(lambda: export_obj(mesh, tmp_path / "m.obj", shading="flat"))


@meshes
@given(st.integers(0, 6), st.integers(0, 6), st.data())
def test_usable_faces_of_random_arrays(n_vertices, n_faces, data):
    v = np.array(data.draw(st.lists(numbers, min_size=3 * n_vertices, max_size=3 * n_vertices))).reshape(-1, 3)
    f = np.array(data.draw(st.lists(st.integers(-2, 8), min_size=3 * n_faces, max_size=3 * n_faces)),
                 dtype=np.int64).reshape(-1, 3)
    try:
        ok, counts = usable_faces(v, f)
    except TexfuseError as exc:
        assert "out of range" in str(exc)
        assert f.size and (f.min() < 0 or f.max() >= n_vertices)
        return
    assert ok.shape == (n_faces,) and sum(counts.values()) + ok.sum() == n_faces


@pytest.mark.parametrize("scale", [1e-300, 1e149, 1e151])
def test_extreme_scales_render_or_refuse(scale):
    m = _base()
    m.vertices = m.vertices * scale
    _only_texfuse_errors(lambda: render(m, None, ["point:0,0,3"], size=(8, 8), specular=0.5))
