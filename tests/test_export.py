"""OBJ + MTL + PNG and GLB export: files load back in trimesh; the GLB passes the Khronos validator."""

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import trimesh
from skimage import data, segmentation

from texfuse import TexfuseError
from texfuse.export import export_glb, export_obj
from texfuse.fusion import FusionResult
from texfuse.mapping import map_texture
from texfuse.mesh import Mesh, TexturedMesh, load_mesh, primitive

VALIDATOR_JS = Path(__file__).with_name("gltf_validate.js")


def _validator():
    """The gltf-validator package folder and node, or a skip reason."""
    folder = Path(os.environ.get("TEXFUSE_GLTF_VALIDATOR")
                  or Path(__file__).parents[1] / ".ci/node/node_modules/gltf-validator")
    node = shutil.which("node")
    if node is None:
        pytest.skip("node is not installed; the glTF validator cannot run")
    if not (folder / "package.json").is_file():
        pytest.skip(f"gltf-validator not found at {folder} (npm install --prefix .ci/node gltf-validator)")
    return node, folder


@pytest.fixture(scope="module")
def mapped():
    image = data.astronaut()[::2, ::2].copy()
    labels = segmentation.slic(image, n_segments=100, start_label=0).astype(np.int32)
    r = int(labels.max()) + 1
    fr = FusionResult(image, np.zeros(labels.shape, np.int64), labels, np.zeros(labels.shape, bool),
                      np.zeros(r, np.int64), np.zeros((2, r)), np.ones((2, r)), image)
    return map_texture(primitive("torus"), fr)


@pytest.fixture(scope="module")
def textured(mapped):
    return mapped[0]


def _texture_of(tm):
    material = tm.visual.material
    image = getattr(material, "baseColorTexture", None) or getattr(material, "image", None)
    return np.asarray(image.convert("RGB"))


@pytest.mark.parametrize("kind", ["obj", "glb"])
def test_round_trip_in_trimesh(tmp_path, textured, kind):
    path = tmp_path / f"mesh.{kind}"
    (export_obj if kind == "obj" else export_glb)(textured, path)
    back = trimesh.load(path, process=False, force="mesh")
    assert back.faces.shape == textured.faces.shape
    # same corners in the same face order, same UVs per corner (v up in both)
    assert np.allclose(back.vertices[back.faces], textured.vertices[textured.faces], atol=1e-6)
    assert np.allclose(back.visual.uv[back.faces], textured.uvs, atol=1e-6)
    assert np.array_equal(_texture_of(back), textured.texture)


@pytest.mark.parametrize("kind", ["obj", "glb"])
def test_round_trip_in_load_mesh(tmp_path, textured, kind):
    path = tmp_path / f"mesh.{kind}"
    (export_obj if kind == "obj" else export_glb)(textured, path)
    mesh = load_mesh(path)
    assert mesh.faces.shape == textured.faces.shape
    assert np.allclose(mesh.uvs, textured.uvs, atol=1e-6)
    assert np.array_equal(mesh.texture, textured.texture)


def test_obj_files(tmp_path, textured):
    export_obj(textured, tmp_path / "model.obj")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["model.mtl", "model.obj", "model.png"]
    text = (tmp_path / "model.obj").read_text()
    assert "mtllib model.mtl" in text and text.count("\nf ") == len(textured.faces)
    assert "map_Kd model.png" in (tmp_path / "model.mtl").read_text()


def test_glb_passes_the_khronos_validator(tmp_path, textured):
    node, folder = _validator()
    path = export_glb(textured, tmp_path / "model.glb")
    out = subprocess.run([node, str(VALIDATOR_JS), str(folder), str(path)], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    report = json.loads(out.stdout)
    assert report["issues"]["numErrors"] == 0, report["issues"]["messages"]
    assert report["issues"]["numWarnings"] == 0, report["issues"]["messages"]


def test_glb_of_a_small_mesh_validates(tmp_path):
    node, folder = _validator()
    mesh = TexturedMesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]], [[[0, 0], [1, 0], [0, 1]]],
                        np.full((2, 3, 3), 200, np.uint8))
    path = export_glb(mesh, tmp_path / "one.glb")
    out = subprocess.run([node, str(VALIDATOR_JS), str(folder), str(path)], capture_output=True, text=True,
                         timeout=120)
    assert json.loads(out.stdout)["issues"]["numErrors"] == 0


def test_input_not_modified(tmp_path, textured):
    before = [a.copy() for a in (textured.vertices, textured.faces, textured.uvs, textured.texture)]
    export_glb(textured, tmp_path / "a.glb")
    export_obj(textured, tmp_path / "a.obj")
    after = (textured.vertices, textured.faces, textured.uvs, textured.texture)
    assert all(np.array_equal(a, b) for a, b in zip(before, after))


def test_bad_input(tmp_path, textured):
    with pytest.raises(TexfuseError, match="TexturedMesh"):
        export_glb(Mesh(np.zeros((3, 3)), [[0, 1, 2]]), tmp_path / "a.glb")
    with pytest.raises(TexfuseError, match="does not exist"):
        export_obj(textured, tmp_path / "no" / "a.obj")
    nan = TexturedMesh([[0, 0, np.nan], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]], np.zeros((1, 3, 2)),
                       np.zeros((1, 1, 3), np.uint8))
    with pytest.raises(TexfuseError, match="non-finite"):
        export_glb(nan, tmp_path / "a.glb")
    assert not any(tmp_path.iterdir())  # nothing half-written


# ------------------------------------------------------------------ normals
import naive_raster as nr  # noqa: E402
from texfuse.geometry import corner_normals  # noqa: E402


def _cube():
    m = primitive("cube")
    corners = m.vertices[m.faces]
    return TexturedMesh(m.vertices, m.faces, corners[:, :, :2] * 0.25 + 0.5, np.full((4, 4, 3), 200, np.uint8))


def _obj_normals(path):
    """(F, 3, 3) corner normals of an OBJ written as f v/vt/vn, read with plain text parsing."""
    vn, corners = [], []
    for line in Path(path).read_text().splitlines():
        if line.startswith("vn "):
            vn.append([float(x) for x in line.split()[1:]])
        elif line.startswith("f "):
            corners.append([int(c.split("/")[2]) - 1 for c in line.split()[1:]])
    return np.array(vn)[np.array(corners)]


@pytest.mark.parametrize("shading, crease", [("smooth", 30.0), ("smooth", 180.0), ("flat", 30.0)])
def test_exports_carry_the_render_normals(tmp_path, textured, shading, crease):
    expected = nr.naive_corner_normals(textured.vertices, textured.faces, 180.0 if shading == "flat" else crease)
    if shading == "flat":
        face_n, _ = nr.naive_normals(textured.vertices, textured.faces)
        expected = np.repeat(face_n[:, None], 3, axis=1)
    glb = nr.read_glb(export_glb(textured, tmp_path / "m.glb", shading=shading, crease_angle=crease))
    got = glb["normal"][glb["indices"]]
    assert np.allclose(got, expected, atol=1e-6)
    assert np.allclose(glb["position"][glb["indices"]], textured.vertices[textured.faces], atol=1e-6)
    obj = export_obj(textured, tmp_path / "m.obj", shading=shading, crease_angle=crease)
    assert np.allclose(_obj_normals(obj), expected, atol=1e-8)


def test_cube_exports_flat_faces_and_sphere_smooth_ones(tmp_path):
    glb = nr.read_glb(export_glb(_cube(), tmp_path / "cube.glb"))  # smooth, crease 30
    n, idx, pos = glb["normal"], glb["indices"], glb["position"]
    assert len(pos) == 24  # 8 corners, each split into its 3 faces' normals
    face_n = np.cross(pos[idx[:, 1]] - pos[idx[:, 0]], pos[idx[:, 2]] - pos[idx[:, 0]])
    face_n /= np.linalg.norm(face_n, axis=1, keepdims=True)
    assert np.allclose(n[idx], face_n[:, None, :], atol=1e-6)
    # the same cube with crease_angle 180: 8 vertices, each normal the sum over its 4 or 5 triangles,
    # pointing out of its corner
    glb = nr.read_glb(export_glb(_cube(), tmp_path / "cube180.glb", crease_angle=180))
    assert len(glb["position"]) == 8
    assert np.all(np.sum(glb["normal"] * glb["position"], axis=1) / np.sqrt(3) > 0.9)
    # a sphere stays smooth at 30 degrees: one normal per vertex, close to radial
    s = primitive("sphere", subdivisions=2)
    ts = TexturedMesh(s.vertices, s.faces, np.zeros((len(s.faces), 3, 2)), np.zeros((1, 1, 3), np.uint8))
    glb = nr.read_glb(export_glb(ts, tmp_path / "ball.glb"))
    assert len(glb["position"]) == len(s.vertices)
    assert np.all(np.sum(glb["normal"] * glb["position"], axis=1) > 0.99)


def test_flat_glb_validates_and_splits_every_face(tmp_path):
    node, folder = _validator()
    path = export_glb(_cube(), tmp_path / "flat.glb", shading="flat")
    assert len(nr.read_glb(path)["position"]) == 24
    out = subprocess.run([node, str(VALIDATOR_JS), str(folder), str(path)], capture_output=True, text=True,
                         timeout=120)
    issues = json.loads(out.stdout)["issues"]
    assert issues["numErrors"] == 0 and issues["numWarnings"] == 0, issues["messages"]


def test_own_normals_are_written(tmp_path):
    cube = _cube()
    own = np.zeros((12, 3, 3))
    own[..., 1] = 2.0  # every corner +y, not unit: written unit
    with_own = TexturedMesh(cube.vertices, cube.faces, cube.uvs, cube.texture, normals=own)
    glb = nr.read_glb(export_glb(with_own, tmp_path / "own.glb"))
    assert np.allclose(glb["normal"], [0, 1, 0])
    assert np.allclose(_obj_normals(export_obj(with_own, tmp_path / "own.obj")), [0, 1, 0])
    # flat shading ignores them, as render does
    glb = nr.read_glb(export_glb(with_own, tmp_path / "flat.glb", shading="flat"))
    assert not np.allclose(glb["normal"], [0, 1, 0])
    normals, ok = corner_normals(cube.vertices, cube.faces, "smooth", 30.0, own)
    assert ok.all() and np.allclose(normals, [0, 1, 0])


def test_mutated_mesh_is_refused(tmp_path, textured):
    broken = TexturedMesh(textured.vertices, textured.faces.copy(), textured.uvs, textured.texture)
    broken.faces[0, 0] = 10**9
    with pytest.raises(TexfuseError, match="out of range"):
        export_glb(broken, tmp_path / "a.glb")
    broken = TexturedMesh(textured.vertices, textured.faces, textured.uvs, textured.texture)
    broken.vertices = broken.vertices[:, :2]
    with pytest.raises(TexfuseError, match=r"vertices.*\(V, 3\)"):
        export_obj(broken, tmp_path / "a.obj")
    with pytest.raises(TexfuseError, match="crease_angle"):
        export_glb(textured, tmp_path / "a.glb", crease_angle=200)
    assert not any(tmp_path.iterdir())


def test_coordinates_beyond_float32_are_refused(tmp_path):
    m = _cube()
    m.vertices = m.vertices * 1e300
    with pytest.raises(TexfuseError, match="too large for glTF's float32"):
        export_glb(m, tmp_path / "a.glb")
    assert not any(tmp_path.iterdir())


def test_texture_encoded_once_gives_the_same_files(tmp_path, mapped):
    from texfuse.export import png_bytes
    from texfuse.pipeline import write_model

    textured, report = mapped
    png = png_bytes(textured.texture)
    for name, kw in (("own", {}), ("given", {"texture_png": png})):
        (tmp_path / name).mkdir()
        export_obj(textured, tmp_path / name / "m.obj", **kw)
        export_glb(textured, tmp_path / name / "m.glb", **kw)
    for f in ("m.obj", "m.mtl", "m.png", "m.glb"):
        assert (tmp_path / "own" / f).read_bytes() == (tmp_path / "given" / f).read_bytes(), f
    assert (tmp_path / "own" / "m.png").read_bytes() == png
    # run's model files: atlas.png, model.png and the GLB's image are one encoding of the atlas
    (tmp_path / "run").mkdir()
    write_model(tmp_path / "run", textured, report)
    glb = (tmp_path / "run" / "model.glb").read_bytes()
    assert (tmp_path / "run" / "atlas.png").read_bytes() == (tmp_path / "run" / "model.png").read_bytes() == png
    assert png in glb
