"""Property-based tests (hypothesis) of the renderer and exporters: whatever a mesh holds or was changed
to, only TexfuseError comes out, never a crash, a hang or a numba error (issue 8)."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from texfuse import Camera, TexfuseError, TexturedMesh, render
from texfuse.export import export_glb, export_obj
from texfuse.geometry import usable_faces
from texfuse.raster import render_per_light

SETTINGS = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])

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


@SETTINGS
@given(mutated())
def test_render_of_a_mutated_mesh(mesh):
    _only_texfuse_errors(lambda: render(mesh, None, ["dir:1,-1,-1"], size=(12, 10), ssaa=2, specular=0.2))
    _only_texfuse_errors(lambda: render(mesh, Camera((0, 0, 3), (0, 0, 0)), [], size=(8, 8), shading="flat"))
    _only_texfuse_errors(lambda: render_per_light(mesh, None, ["dir:1,-1,-1", "point:0,1,2"], size=(8, 8)))


@SETTINGS
@given(mutated())
def test_export_of_a_mutated_mesh(tmp_path, mesh):
    _only_texfuse_errors(lambda: export_glb(mesh, tmp_path / "m.glb"))
    _only_texfuse_errors(lambda: export_obj(mesh, tmp_path / "m.obj", shading="flat"))


@SETTINGS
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
