"""texfuse render: the subcommand writes the image(s); bad input is one line and exit 2."""

import numpy as np
import pytest
import skimage.data
import trimesh
from PIL import Image

import naive_raster as nr
from texfuse.cli import main


@pytest.fixture(scope="module")
def model(tmp_path_factory):
    """An icosphere with its own UVs and texture, as an OBJ (+ MTL + PNG)."""
    from texfuse import export_obj

    path = tmp_path_factory.mktemp("model") / "ball.obj"
    export_obj(nr.icosphere(2, np.ascontiguousarray(skimage.data.astronaut()[::8, ::8])), path)
    return path


def test_render_writes_the_image(model, tmp_path):
    out = tmp_path / "out.png"
    rc = main(["render", str(model), "-o", str(out), "--light", "dir:1,-1,-1", "--light", "point:0,2,3",
               "--shading", "flat", "--size", "64x48", "-q"])
    assert rc == 0
    img = np.asarray(Image.open(out))
    assert img.shape == (48, 64, 3)
    assert img[24, 32].sum() > 0 and np.all(img[0, 0] == 0)  # the ball in the middle, black around


def test_render_per_light(model, tmp_path):
    out = tmp_path / "r.png"
    rc = main(["render", str(model), "-o", str(out), "--light", "dir:1,-1,-1", "--light", "dir:-1,0,-1:intensity=0.5",
               "--size", "32x32", "--per-light", "--ssaa", "2", "--background", "10,20,30", "-q"])
    assert rc == 0
    for name in ("r.png", "r_light1.png", "r_light2.png"):
        assert np.asarray(Image.open(tmp_path / name)).shape == (32, 32, 3)
    assert np.all(np.asarray(Image.open(out))[0, 0] == [10, 20, 30])


def test_texture_option_replaces_the_texture(model, tmp_path):
    red = tmp_path / "red.png"
    Image.fromarray(np.full((4, 4, 3), [255, 0, 0], np.uint8)).save(red)
    out = tmp_path / "red_ball.png"
    assert main(["render", str(model), "-o", str(out), "--texture", str(red), "--size", "16x16",
                 "--ambient", "1", "-q"]) == 0
    img = np.asarray(Image.open(out))
    assert np.all(img[8, 8] == [255, 0, 0])


def test_untextured_model_renders_grey(tmp_path):
    path = tmp_path / "box.stl"
    trimesh.creation.box().export(path)
    out = tmp_path / "box.png"
    assert main(["render", str(path), "-o", str(out), "--size", "16x16", "--eye", "3,2,4", "-q"]) == 0
    img = np.asarray(Image.open(out))
    assert img[8, 8].sum() > 0 and len(np.unique(img[8, 8])) == 1  # grey


@pytest.mark.parametrize("extra, message", [
    (["--size", "0x10"], "size"), (["--size", "99999x10"], "size"), (["--light", "sun:1,1,1"], "light"),
    (["--light", "dir:0,0,0"], "zero vector"), (["--background", "1,2"], "background"),
    (["--eye", "0,0,0", "--target", "0,0,0"], "target"), (["--ssaa", "40"], "ssaa"),
])
def test_bad_input_is_one_line_and_exit_2(model, tmp_path, capsys, extra, message):
    out = tmp_path / "bad.png"
    assert main(["render", str(model), "-o", str(out), "-q"] + extra) == 2
    err = capsys.readouterr().err
    assert err.startswith("texfuse: error:") and message in err and err.count("\n") == 1
    assert not out.exists() and list(tmp_path.iterdir()) == []  # no partial output


@pytest.mark.parametrize("extra, message", [
    (["--target", "1,2,3"], "--target needs --eye"),  # was ignored: the framed view, exit 0
    (["--fov", "nan"], "--fov must be"), (["--fov", "180"], "--fov must be"), (["--fov", "-5"], "--fov must be"),
    (["--eye", "1,2"], "--eye '1,2' must be 3 finite numbers"),
    (["--eye=1e300,0,0"], "--eye '1e300,0,0' is too far out (coordinates at most 1e+150)"),  # was a numpy warning
])
def test_camera_options_are_checked_before_the_model_is_loaded(model, tmp_path, capsys, monkeypatch, extra,
                                                               message):
    import texfuse

    monkeypatch.setattr(texfuse, "load_mesh", lambda *a, **k: pytest.fail("the model was loaded before the check"))
    assert main(["render", str(model), "-o", str(tmp_path / "x.png"), "-q", *extra]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1, err
    assert list(tmp_path.iterdir()) == []


def test_missing_model_and_bad_output(tmp_path, capsys, model):
    assert main(["render", str(tmp_path / "nope.obj"), "-o", str(tmp_path / "x.png"), "-q"]) == 2
    assert main(["render", str(model), "-o", str(tmp_path / "no" / "x.png"), "-q"]) == 2
    assert main(["render", str(model), "-o", str(tmp_path / "x.xyz"), "--size", "8x8", "-q"]) == 2
    err = capsys.readouterr().err
    assert err.count("texfuse: error:") == 3
