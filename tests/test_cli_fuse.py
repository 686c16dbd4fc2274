import json

import numpy as np
import pytest
from PIL import Image

from texfuse.cli import main


@pytest.fixture
def pair(tmp_path):
    from skimage import data

    a = data.astronaut()[::4, ::4]
    b = a // 2
    pa, pb = tmp_path / "a.png", tmp_path / "b.png"
    Image.fromarray(a).save(pa)
    Image.fromarray(b).save(pb)
    return pa, pb


def test_fuse_writes_output_intermediates_and_json(tmp_path, pair, capsys):
    out = tmp_path / "fused.png"
    inter = tmp_path / "inter"
    rc = main(["fuse", str(pair[0]), str(pair[1]), "-o", str(out), "--save-intermediates", str(inter),
               "--json", "--min-region", "8", "--select", "entropy", "--angles", "0", "1.5707963267948966"])
    assert rc == 0
    summary = json.loads(capsys.readouterr().out)
    fused = np.asarray(Image.open(out))
    assert fused.shape == (128, 128, 3)
    assert summary["regions"] == sum(summary["regions_per_input"]) > 1
    assert summary["params"]["select"] == "entropy" and summary["params"]["min_region"] == 8
    for name in ("intermediate.png", "segmentation.png", "decision.png"):
        assert np.asarray(Image.open(inter / name)).shape == (128, 128, 3)
    rows = (inter / "regions.csv").read_text().splitlines()
    assert len(rows) == summary["regions"] + 1 and rows[0].startswith("region,area")
    assert not list(tmp_path.glob(".*part*"))  # no temporary files left


def test_quiet_prints_nothing(tmp_path, pair, capsys):
    assert main(["fuse", str(pair[0]), str(pair[1]), "-o", str(tmp_path / "f.png"), "-q"]) == 0
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err == ""


@pytest.mark.parametrize("argv_tail, message", [
    (["-o", "{tmp}/f.png"], "only one image"),
    (["{b}", "-o", "{tmp}/missing/f.png"], "does not exist"),
    (["{tmp}/nope.png", "-o", "{tmp}/f.png"], "nope.png' does not exist"),
    (["{small}", "-o", "{tmp}/f.png"], "differ in size"),
    (["{b}", "-o", "{tmp}/f.xyz"], "unknown image format"),
    (["{b}", "-o", "{tmp}/f.png", "--seg-levels", "0"], "`--seg-levels` must be an integer in 1..255, got '0'"),
    (["{b}", "-o", "{tmp}/f.png", "--glcm-levels", "1"], "`--glcm-levels`"),
])
def test_bad_input_is_one_line_and_exit_2(tmp_path, pair, capsys, argv_tail, message):
    small = tmp_path / "small.png"
    Image.fromarray(np.zeros((5, 5, 3), np.uint8)).save(small)
    fmt = dict(tmp=tmp_path, b=pair[1], small=small)
    argv = ["fuse", str(pair[0])] + [a.format(**fmt) for a in argv_tail]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1 and "Traceback" not in err
    assert not (tmp_path / "f.png").exists()


def test_resize_option(tmp_path, pair):
    small = tmp_path / "small.png"
    Image.fromarray(np.zeros((50, 60, 3), np.uint8)).save(small)
    out = tmp_path / "f.png"
    assert main(["fuse", str(pair[0]), str(small), "-o", str(out), "--resize", "-q"]) == 0
    assert np.asarray(Image.open(out)).shape == (128, 128, 3)


def test_usage_error_is_exit_2(capsys):
    assert main(["fuse"]) == 2
    assert main(["fuse", "a.png", "b.png", "-o", "f.png", "--pixel-rule", "median"]) == 2
