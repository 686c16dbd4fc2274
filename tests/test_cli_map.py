"""``texfuse map``: the files it writes, its JSON, and bad input as one line + exit 2."""

import json

import numpy as np
import pytest
import trimesh
from PIL import Image
from skimage import data, filters

from texfuse.cli import main


@pytest.fixture(scope="module")
def images(tmp_path_factory):
    folder = tmp_path_factory.mktemp("images")
    a = data.astronaut()[::4, ::4]
    b = (filters.gaussian(a, 2, channel_axis=-1) * 255).astype(np.uint8)
    paths = [folder / "a.png", folder / "b.png"]
    for p, im in zip(paths, (a, b)):
        Image.fromarray(im).save(p)
    return [str(p) for p in paths]


def test_map_primitive_writes_everything(tmp_path, images):
    before = [open(p, "rb").read() for p in images]
    out = tmp_path / "out"
    assert main(["map", "--primitive", "torus", *images, "-o", str(out), "-q"]) == 0
    names = {p.name for p in out.iterdir()}
    assert names == {"fused.png", "atlas.png", "textured.obj", "textured.mtl", "textured.png",
                     "textured.glb", "mapping.json"}
    report = json.loads((out / "mapping.json").read_text())
    assert report["mapping"]["mapping"] == "segments" and report["mapping"]["matched_count"] > 0
    glb = trimesh.load(out / "textured.glb", process=False, force="mesh")
    assert len(glb.faces) == report["faces"] == 64 * 32 * 2
    atlas = np.asarray(Image.open(out / "atlas.png"))
    assert list(atlas.shape[:2]) == report["mapping"]["atlas_size"]
    assert [open(p, "rb").read() for p in images] == before  # inputs untouched


def test_map_mesh_file_uv_and_json(tmp_path, images, capsys):
    mesh = tmp_path / "ball.ply"
    trimesh.creation.icosphere(subdivisions=2).export(mesh)
    out = tmp_path / "out"
    code = main(["map", "--mesh", str(mesh), *images, "-o", str(out), "--mapping", "uv",
                 "--projection", "spherical", "--json"])
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["faces"] == 320 and summary["charts"] == 0
    obj = trimesh.load(out / "textured.obj", process=False, force="mesh")
    assert len(obj.faces) == 320


def test_map_primitive_size_and_options(tmp_path, images):
    out = tmp_path / "out"
    assert main(["map", "--primitive", "sphere", "--size", "subdivisions=2", "--size", "radius=3", *images,
                 "-o", str(out), "-q", "--charts", "triangles", "--tol", "3", "--texel-scale", "cover"]) == 0
    report = json.loads((out / "mapping.json").read_text())["mapping"]
    assert report["charts"] == 320 and report["params"]["charts"] == "triangles"
    assert report["texel_scale"] == pytest.approx(np.sqrt(4 * np.pi * 9 / (128 * 128)), rel=0.05)


@pytest.mark.parametrize("argv, message", [
    (["--mesh", "{tmp}/missing.obj"], "missing.obj"),
    (["--mesh", "{tmp}/points.obj"], "point cloud"),
    (["--primitive", "cube", "--size", "radius=2"], "radius"),
    (["--primitive", "cube", "--size", "big"], "--size"),
    (["--primitive", "cube", "--texel-scale", "huge"], "--texel-scale"),
    (["--primitive", "cube", "--tol", "0.5"], "tol"),
    (["--mesh", "{tmp}/points.obj", "--size", "radius=1"], "--size"),
])
def test_bad_input_is_one_line(tmp_path, images, capsys, argv, message):
    (tmp_path / "points.obj").write_text("v 0 0 0\nv 1 0 0\n")
    argv = [a.format(tmp=tmp_path) for a in argv]
    assert main(["map", *argv, *images, "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("texfuse: error:") and message in err and "\n" not in err
    assert not (tmp_path / "out").exists()


def test_output_is_a_file(tmp_path, images, capsys):
    (tmp_path / "out").write_text("x")
    assert main(["map", "--primitive", "cube", *images, "-o", str(tmp_path / "out")]) == 2
    assert "is a file" in capsys.readouterr().err


def test_mesh_and_primitive_exclusive(tmp_path, images):
    assert main(["map", "--primitive", "cube", "--mesh", "x.obj", *images, "-o", str(tmp_path)]) == 2
