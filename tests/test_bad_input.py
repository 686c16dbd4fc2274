"""Bad input across the mesh and render side: a one-line TexfuseError naming the parameter, never a traceback."""

import numpy as np
import pytest
from PIL import Image

from texfuse import (Camera, DirectionalLight, FusionResult, TexfuseError, TexturedMesh, export_glb, export_obj,
                     map_texture, primitive)
from texfuse.cli import main


def _fusion(h=32, w=32):
    fused = np.random.default_rng(0).integers(0, 256, (h, w, 3), dtype=np.uint8)
    labels = np.zeros((h, w), np.int32)
    labels[:, w // 2:] = 1
    z = np.zeros((1, 2))
    return FusionResult(intermediate=fused, source_map=np.zeros((h, w), np.int32), labels=labels,
                        dams=np.zeros((h, w), bool), choice=np.zeros(2, np.int64), contrast=z, entropy=z,
                        fused=fused)


def test_uv_mapping_skips_and_counts_faces_with_non_finite_uvs(tmp_path):
    mesh = primitive("plane", segments=2)
    mesh.uvs[1, 0, 0] = np.nan
    fusion = _fusion()
    textured, report = map_texture(mesh, fusion, mapping="uv", projection="mesh")
    assert report.skipped_faces["non_finite_uv"] == 1 and len(textured.faces) == len(mesh.faces) - 1
    assert np.isfinite(textured.uvs).all()
    export_glb(textured, tmp_path / "m.glb")  # the result exports
    assert not np.shares_memory(textured.texture, fusion.fused)


def test_camera_and_light_numbers():
    with pytest.raises(TexfuseError, match="`fov_y_deg` must be in"):
        Camera.frame(primitive("cube").vertices, fov_y_deg=0)
    with pytest.raises(TexfuseError, match="`near` must be a number"):
        Camera((0, 0, 3), (0, 0, 0), near="close")
    with pytest.raises(TexfuseError, match="`intensity` must be a number"):
        DirectionalLight((0, 0, -1), intensity="bright")
    with pytest.raises(TexfuseError, match="`radius` of primitive 'sphere' must be a number"):
        primitive("sphere", radius="a")


def test_export_obj_needs_an_obj_suffix(tmp_path):
    mesh = primitive("plane")
    textured = TexturedMesh(mesh.vertices, mesh.faces, mesh.uvs, np.zeros((2, 2, 3), np.uint8))
    with pytest.raises(TexfuseError, match="must end in .obj"):
        export_obj(textured, tmp_path / "model.png")
    assert list(tmp_path.iterdir()) == []


@pytest.fixture
def plane_obj(tmp_path):
    mesh = primitive("plane")
    path = tmp_path / "plane.obj"
    export_obj(TexturedMesh(mesh.vertices, mesh.faces, mesh.uvs, np.zeros((4, 4, 3), np.uint8)), path)
    return path


def test_render_texture_that_is_not_an_image(tmp_path, plane_obj, capsys):
    bad = tmp_path / "bad.png"
    bad.write_text("not an image")
    assert main(["render", str(plane_obj), "-o", str(tmp_path / "o.png"), "--texture", str(bad), "-q"]) == 2
    err = capsys.readouterr().err
    assert "bad.png" in err and err.count("\n") == 1 and "Traceback" not in err


def test_render_16_bit_texture_is_divided_by_257(tmp_path, plane_obj):
    tex = tmp_path / "t16.png"
    Image.fromarray(np.full((4, 4), 32896, np.uint16)).save(tex)  # 32896 / 257 = 128
    out = tmp_path / "o.png"
    assert main(["render", str(plane_obj), "-o", str(out), "--texture", str(tex), "--ambient", "1",
                 "--light", "dir:0,0,-1:intensity=0", "--size", "16x16", "--eye=0,0,3", "-q"]) == 0
    assert np.asarray(Image.open(out))[8, 8].tolist() == [128, 128, 128]
