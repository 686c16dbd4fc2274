"""``texfuse map``: the files it writes, its JSON, and bad input as one line + exit 2."""

import json
from pathlib import Path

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
    before = [Path(p).read_bytes() for p in images]
    out = tmp_path / "out"
    assert main(["map", "--primitive", "torus", *images, "-o", str(out), "-q"]) == 0
    names = {p.name for p in out.iterdir()}
    # the folder of `texfuse run` without the renders, written the same way
    assert names == {"intermediate.png", "segmentation.png", "decision.png", "regions.csv", "fused.png",
                     "atlas.png", "model.obj", "model.mtl", "model.png", "model.glb", "mapping.json",
                     "panel.png", "report.json", "report.html", ".texfuse-output"}
    mapping = json.loads((out / "mapping.json").read_text())
    report = json.loads((out / "report.json").read_text())
    assert mapping["mapping"] == "segments" and mapping["matched_count"] > 0
    assert report["mapping"]["matched_count"] == mapping["matched_count"]  # run's schema
    glb = trimesh.load(out / "model.glb", process=False, force="mesh")
    assert len(glb.faces) == 64 * 32 * 2
    atlas = np.asarray(Image.open(out / "atlas.png"))
    assert list(atlas.shape[1::-1]) == mapping["atlas_size"]
    assert [Path(p).read_bytes() for p in images] == before  # inputs untouched


def test_map_mesh_file_uv_and_json(tmp_path, images, capsys):
    mesh = tmp_path / "ball.ply"
    trimesh.creation.icosphere(subdivisions=2).export(mesh)
    out = tmp_path / "out"
    code = main(["map", "--mesh", str(mesh), *images, "-o", str(out), "--mapping", "uv",
                 "--projection", "spherical", "--json"])
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["mapping"]["charts"] == 0 and summary["output"] == str(out)
    assert json.loads((out / "mapping.json").read_text())["projection"] == "spherical"
    obj = trimesh.load(out / "model.obj", process=False, force="mesh")
    assert len(obj.faces) == 320


def test_map_primitive_size_and_options(tmp_path, images):
    out = tmp_path / "out"
    assert main(["map", "--primitive", "sphere", "--primitive-size", "subdivisions=2", "--primitive-size", "radius=3",
                 *images, "-o", str(out), "-q", "--charts", "triangles", "--tol", "3", "--texel-scale", "cover"]) == 0
    report = json.loads((out / "mapping.json").read_text())
    assert report["charts"] == 320 and report["params"]["charts"] == "triangles"
    assert report["texel_scale"] == pytest.approx(np.sqrt(4 * np.pi * 9 / (128 * 128)), rel=0.05)


@pytest.mark.parametrize("argv, message", [
    (["--mesh", "{tmp}/missing.obj"], "missing.obj"),
    (["--mesh", "{tmp}/points.obj"], "point cloud"),
    (["--primitive", "cube", "--primitive-size", "radius=2"], "radius"),
    (["--primitive", "cube", "--primitive-size", "big"], "--primitive-size"),
    (["--primitive", "cube", "--texel-scale", "huge"], "--texel-scale"),
    (["--primitive", "cube", "--tol", "0.5"], "tol"),
    (["--mesh", "{tmp}/points.obj", "--primitive-size", "radius=1"], "--primitive-size"),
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


def test_old_size_option_still_works_with_a_warning(tmp_path, images, capsys):
    out = tmp_path / "out"
    assert main(["map", "--primitive", "sphere", "--size", "subdivisions=1", *images, "-o", str(out)]) == 0
    assert "--size is deprecated; use --primitive-size" in capsys.readouterr().err
    assert json.loads((out / "mapping.json").read_text())["charts"] > 0
    assert len(trimesh.load(out / "model.obj", process=False, force="mesh").faces) == 80
