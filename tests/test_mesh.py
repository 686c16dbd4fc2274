"""Mesh types, load_mesh (through trimesh) and the built-in primitives."""

import numpy as np
import pytest
import trimesh

from texfuse import TexfuseError
from texfuse.mesh import Mesh, TexturedMesh, load_mesh, primitive


@pytest.mark.parametrize("name, faces", [("sphere", 1280), ("torus", 64 * 32 * 2), ("cube", 12),
                                         ("plane", 2), ("cylinder", 128)])
def test_primitive_face_counts_and_outward(name, faces):
    mesh = primitive(name)
    assert mesh.faces.shape == (faces, 3) and mesh.faces.dtype == np.int64
    assert mesh.vertices.dtype == np.float64
    tm = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)
    if name == "plane":
        normal = np.cross(*(mesh.vertices[mesh.faces[0, 1:]] - mesh.vertices[mesh.faces[0, 0]]))
        assert normal[2] > 0
        assert mesh.uvs.shape == (2, 3, 2)
    else:
        assert tm.is_watertight and tm.is_winding_consistent
        assert tm.volume > 0  # counter-clockwise seen from outside


def test_primitive_sizes():
    assert np.allclose(np.abs(primitive("cube", size=3.0).vertices), 1.5)
    assert np.allclose(np.linalg.norm(primitive("sphere", radius=2.0, subdivisions=1).vertices, axis=1), 2.0)
    assert primitive("sphere", subdivisions=2).faces.shape == (320, 3)
    assert primitive("plane", segments=4).faces.shape == (32, 3)
    assert np.ptp(primitive("cylinder", height=5.0).vertices[:, 2]) == pytest.approx(5.0)


@pytest.mark.parametrize("name, size", [("cone", {}), ("cube", {"radius": 1}), ("sphere", {"radius": -1}),
                                        ("torus", {"major_sections": 2}), ("sphere", {"subdivisions": 1.5}),
                                        ("plane", {"size": float("nan")})])
def test_primitive_bad(name, size):
    with pytest.raises(TexfuseError):
        primitive(name, **size)


def test_mesh_validation():
    with pytest.raises(TexfuseError, match="out of range"):
        Mesh(np.zeros((3, 3)), [[0, 1, 3]])
    with pytest.raises(TexfuseError, match="vertices"):
        Mesh(np.zeros((3, 2)), [[0, 1, 2]])
    with pytest.raises(TexfuseError, match="uvs"):
        TexturedMesh(np.zeros((3, 3)), [[0, 1, 2]], np.zeros((2, 3, 2)), np.zeros((2, 2, 3)))


def _write(path, text):
    path.write_text(text)
    return path


def test_load_obj_quads_polygons_and_uvs(tmp_path):
    obj = _write(tmp_path / "quad.obj", "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n"
                 "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nf 1/1 2/2 3/3 4/4\n")
    mesh = load_mesh(obj)
    assert mesh.faces.shape == (2, 3) and mesh.name == "quad"
    # every corner's UV equals its vertex's (x, y) here
    assert np.allclose(mesh.uvs, mesh.vertices[mesh.faces][:, :, :2])
    off = _write(tmp_path / "penta.off", "OFF\n5 1 0\n0 0 0\n1 0 0\n1 1 0\n0.5 1.5 0\n0 1 0\n5 0 1 2 3 4\n")
    mesh = load_mesh(off)
    assert mesh.faces.shape == (3, 3) and mesh.uvs is None
    area = 0.5 * np.linalg.norm(np.cross(*(mesh.vertices[mesh.faces[:, 1:]] - mesh.vertices[mesh.faces[:, :1]])
                                         .transpose(1, 0, 2)), axis=1).sum()
    assert area == pytest.approx(1.25)


@pytest.mark.parametrize("suffix", [".ply", ".stl", ".off", ".glb", ".obj"])
def test_load_formats_round_trip(tmp_path, suffix):
    tm = trimesh.creation.icosphere(subdivisions=1)
    path = tmp_path / f"ball{suffix}"
    tm.export(path)
    mesh = load_mesh(path)
    assert mesh.faces.shape == (80, 3)
    assert np.allclose(np.linalg.norm(mesh.vertices, axis=1), 1.0, atol=1e-5)


def test_load_keeps_nan_vertices_for_the_chart_stage(tmp_path):
    path = _write(tmp_path / "nan.obj", "v 0 0 0\nv 1 0 0\nv nan 1 0\nv 0 1 0\nf 1 2 3\nf 1 2 4\n")
    mesh = load_mesh(path)
    assert mesh.faces.shape == (2, 3) and np.isnan(mesh.vertices).any()


@pytest.mark.parametrize("name, text, message", [
    ("points.obj", "v 0 0 0\nv 1 0 0\n", "point cloud"),
    ("points.ply", "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\n"
                   "property float z\nend_header\n0 0 0\n1 0 0\n", "point cloud"),
    ("empty.obj", "", "no"),
    ("garbage.stl", "this is not a mesh", "mesh"),
    ("range.ply", "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                  "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
                  "0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n", "range"),
    ("range.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n", "range|cannot read"),
    ("model.xyz", "1 2 3\n", "unknown format"),
])
def test_load_bad(tmp_path, name, text, message):
    path = _write(tmp_path / name, text)
    with pytest.raises(TexfuseError, match=message) as info:
        load_mesh(path)
    assert name in str(info.value) and "\n" not in str(info.value)


def test_load_missing(tmp_path):
    with pytest.raises(TexfuseError, match="nope.obj' does not exist"):
        load_mesh(tmp_path / "nope.obj")
