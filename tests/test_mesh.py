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


@pytest.mark.parametrize("size", [{}, dict(major_radius=2.0, minor_radius=0.5, major_sections=7, minor_sections=5),
                                  dict(major_radius=1.0, minor_radius=0.9, major_sections=3, minor_sections=3),
                                  dict(major_radius=3.0, minor_radius=1.0, major_sections=200, minor_sections=3),
                                  dict(minor_radius=0.2, major_sections=5, minor_sections=100)])
def test_torus_equals_trimesh(size):
    """texfuse builds its torus itself (no trimesh import at start-up), bit for bit as trimesh does."""
    p = {"major_radius": 1.0, "minor_radius": 0.35, "major_sections": 64, "minor_sections": 32, **size}
    ours = primitive("torus", **size)
    theirs = trimesh.creation.torus(**p)
    assert np.array_equal(ours.vertices, theirs.vertices)
    assert np.array_equal(ours.faces, theirs.faces)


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


# ----------------------------------------------------------------- glTF, written by hand
def _gltf(tmp_path, name="m.gltf", material=False, normals=True, node=None, extensions=None, texture=None):
    """A one-quad glTF (two triangles in z = 0) with an embedded buffer, as a file."""
    import base64
    import io
    import json

    pos = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], np.float32)
    nrm = np.array([[0, 0, 1], [0, 0, 1], [0, 0.6, 0.8], [0, 0, 1]], np.float32)
    uv = np.array([[0, 1], [1, 1], [1, 0], [0, 0]], np.float32)  # glTF: v down from the top
    idx = np.array([0, 1, 2, 0, 2, 3], np.uint16)
    blobs = [pos.tobytes(), nrm.tobytes(), uv.tobytes(), idx.tobytes()]
    views, offset = [], 0
    for b in blobs:
        views.append({"buffer": 0, "byteOffset": offset, "byteLength": len(b)})
        offset += len(b)
    attrs = {"POSITION": 0, "TEXCOORD_0": 2}
    if normals:
        attrs["NORMAL"] = 1
    prim = {"attributes": attrs, "indices": 3}
    doc = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}],
           "nodes": [dict({"mesh": 0}, **(node or {}))], "meshes": [{"primitives": [prim]}],
           "accessors": [{"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3",
                          "min": [0, 0, 0], "max": [1, 1, 0]},
                         {"bufferView": 1, "componentType": 5126, "count": 4, "type": "VEC3"},
                         {"bufferView": 2, "componentType": 5126, "count": 4, "type": "VEC2"},
                         {"bufferView": 3, "componentType": 5123, "count": 6, "type": "SCALAR"}],
           "bufferViews": views,
           "buffers": [{"byteLength": offset,
                        "uri": "data:application/octet-stream;base64," + base64.b64encode(b"".join(blobs)).decode()}]}
    if material or texture is not None:
        prim["material"] = 0
        doc["materials"] = [{"pbrMetallicRoughness": {"baseColorFactor": [1, 1, 1, 1]}}]
    if texture is not None:
        from PIL import Image

        buf = io.BytesIO()
        Image.fromarray(texture).save(buf, format="PNG")
        doc["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"] = {"index": 0}
        doc["textures"] = [{"source": 0}]
        doc["images"] = [{"uri": "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode()}]
    if extensions:
        doc["extensionsUsed"] = doc["extensionsRequired"] = extensions
    path = tmp_path / name
    path.write_text(json.dumps(doc))
    return path


@pytest.mark.parametrize("material", [False, True])
def test_gltf_uvs_and_normals_with_or_without_material(tmp_path, material):
    mesh = load_mesh(_gltf(tmp_path, material=material))
    assert mesh.faces.tolist() == [[0, 1, 2], [0, 2, 3]]
    # every corner's UV (v up) equals its vertex's (x, y): glTF's v = 1 - y flipped back
    assert np.allclose(mesh.uvs, mesh.vertices[mesh.faces][:, :, :2])
    assert np.allclose(mesh.normals[0], [[0, 0, 1], [0, 0, 1], [0, 0.6, 0.8]])
    assert mesh.texture is None
    # trimesh drops these UVs when there is no material: texfuse does not
    if not material:
        tm = trimesh.load(tmp_path / "m.gltf", process=False, force="mesh")
        assert getattr(tm.visual, "uv", None) is None


def test_gltf_texture_and_node_transform(tmp_path):
    tex = np.zeros((2, 3, 3), np.uint8)
    tex[0, :, 0] = 255  # top row red
    # rotate 90 degrees about z and move by (5, 0, 0): x -> y, y -> -x
    node = {"rotation": [0, 0, np.sqrt(0.5), np.sqrt(0.5)], "translation": [5, 0, 0]}
    mesh = load_mesh(_gltf(tmp_path, texture=tex, node=node))
    assert np.array_equal(mesh.texture, tex)
    assert np.allclose(mesh.vertices, [[5, 0, 0], [5, 1, 0], [4, 1, 0], [4, 0, 0]], atol=1e-6)
    assert np.allclose(mesh.normals[0, 2], [0, 0.6, 0.8] @ np.array([[0, 1, 0], [-1, 0, 0], [0, 0, 1]]), atol=1e-6)
    # faces stay counter-clockwise seen from +z
    a, b, c = mesh.vertices[mesh.faces[0]]
    assert np.cross(b - a, c - a)[2] > 0
    mirrored = load_mesh(_gltf(tmp_path, name="mirror.gltf", node={"scale": [-1, 1, 1]}))
    a, b, c = mirrored.vertices[mirrored.faces[0]]
    assert np.cross(b - a, c - a)[2] > 0  # the mirror's winding is turned round


@pytest.mark.parametrize("extension, package", [("KHR_draco_mesh_compression", "DracoPy"),
                                                ("EXT_meshopt_compression", "meshoptimizer")])
def test_compressed_gltf_is_named(tmp_path, extension, package):
    path = _gltf(tmp_path, extensions=[extension])
    with pytest.raises(TexfuseError, match=f"{extension}.*{package}") as info:
        load_mesh(path)
    assert "m.gltf" in str(info.value) and "\n" not in str(info.value)


def test_gltf_buffer_outside_its_folder_is_refused(tmp_path):
    import json

    path = _gltf(tmp_path)
    doc = json.loads(path.read_text())
    doc["buffers"][0]["uri"] = "../../etc/passwd"
    path.write_text(json.dumps(doc))
    with pytest.raises(TexfuseError, match="outside the model's folder"):
        load_mesh(path)


def test_obj_negative_indices_ngons_and_normals(tmp_path):
    text = ("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0.5 1.5 0\n"
            "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvt 0.5 1.5\n"
            "vn 0 0 1\nvn 0 1 0\n"
            "f -5/-5/-1 -4/-4/-1 -3/-3/-1 -1/-1/-1 -2/-2/-1\n"  # a pentagon, negative (relative) indices
            "f 1/1/1 2/2/1 4/4/1\n")
    mesh = load_mesh(_write(tmp_path / "ngon.obj", text))
    assert mesh.faces.shape == (4, 3)
    corners = mesh.vertices[mesh.faces]
    area = 0.5 * np.linalg.norm(np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]), axis=1)
    assert area.sum() == pytest.approx(1.25 + 0.5)
    assert np.allclose(mesh.uvs, corners[:, :, :2])
    # the triangle (0, 0), (1, 0), (0, 1) is the only face with x and y summing to 1 each
    tri = np.flatnonzero(np.isclose(corners[:, :, 0].sum(1), 1) & np.isclose(corners[:, :, 1].sum(1), 1))
    assert len(tri) == 1
    pent = np.setdiff1d(np.arange(4), tri)
    assert np.allclose(mesh.normals[pent], [0, 1, 0]) and np.allclose(mesh.normals[tri], [0, 0, 1])
    quads = load_mesh(_write(tmp_path / "q.obj", "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n"))
    assert quads.faces.shape == (2, 3) and quads.normals is None


# ----------------------------------------------------------------- the mesh types
def test_meshes_compare_without_raising():
    m = primitive("cube")
    other = Mesh(m.vertices, m.faces)
    assert m == m and m != other  # identity, as for Camera and the lights
    t = TexturedMesh(m.vertices, m.faces, np.zeros((12, 3, 2)), np.zeros((1, 1, 3), np.uint8))
    assert t == t and t != TexturedMesh(m.vertices, m.faces, np.zeros((12, 3, 2)), np.zeros((1, 1, 3), np.uint8))
    assert t in [t]


def test_uint16_texture_is_divided_by_257():
    tex = np.array([[[65535, 257, 0], [32896, 128, 65534]]], np.uint16)
    t = TexturedMesh(np.eye(3), [[0, 1, 2]], np.zeros((1, 3, 2)), tex)
    assert t.texture.dtype == np.uint8
    assert t.texture.tolist() == [[[255, 1, 0], [128, 0, 255]]]


def test_normals_are_checked():
    with pytest.raises(TexfuseError, match=r"normals.*\(1, 3, 3\)"):
        TexturedMesh(np.eye(3), [[0, 1, 2]], np.zeros((1, 3, 2)), np.zeros((1, 1, 3)), normals=np.zeros((1, 3)))
