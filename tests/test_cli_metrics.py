"""``texfuse metrics``: the SPEC 11 metrics of a fused image, as a table or JSON; bad input exits 2."""

import json

import numpy as np
import pytest
from PIL import Image

from texfuse.cli import main
from texfuse.metrics import fusion_metrics


@pytest.fixture
def files(tmp_path):
    from skimage import data

    a = data.astronaut()[::4, ::4].copy()
    b = a // 2
    fused = np.maximum(a, b)
    paths = {}
    for name, im in (("a", a), ("b", b), ("f", fused), ("small", a[:50]), ("gray", a[..., 0])):
        paths[name] = tmp_path / f"{name}.png"
        Image.fromarray(im).save(paths[name])
    return paths, (a, b, fused)


def test_json_equals_the_library(files, capsys):
    paths, (a, b, fused) = files
    rc = main(["metrics", str(paths["a"]), str(paths["b"]), "--fused", str(paths["f"]),
               "--reference", str(paths["b"]), "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    want = fusion_metrics([a, b], fused, reference=b)
    assert set(out["metrics"]) == set(want) == {"EN", "SF", "SD", "AG", "MI", "QMI", "QABF", "PSNR", "SSIM"}
    for key, value in want.items():
        assert out["metrics"][key] == pytest.approx(value, rel=1e-12)
    assert out["size"] == [128, 128] and out["fused"] == str(paths["f"])


def test_identical_reference_is_null_psnr_in_json(files, capsys):
    paths, _ = files
    assert main(["metrics", str(paths["a"]), str(paths["b"]), "--fused", str(paths["f"]),
                 "--reference", str(paths["f"]), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["metrics"]["PSNR"] is None and out["metrics"]["SSIM"] == pytest.approx(1.0)


def test_table_lists_every_metric(files, capsys):
    paths, (a, b, fused) = files
    assert main(["metrics", str(paths["a"]), str(paths["b"]), str(paths["gray"]), "--fused", str(paths["f"])]) == 0
    text = capsys.readouterr().out
    for label in ("EN", "SF", "SD", "AG", "MI", "QMI", "Q^AB/F"):
        assert label in text
    assert "PSNR" not in text and "3 sources" in text
    gray = np.asarray(Image.open(paths["gray"]))
    assert f"{fusion_metrics([a, b, gray], fused)['QABF']:.4f}" in text


def test_quiet_prints_nothing(files, capsys):
    paths, _ = files
    assert main(["metrics", "-q", str(paths["a"]), str(paths["b"]), "--fused", str(paths["f"])]) == 0
    assert capsys.readouterr().out == ""


@pytest.mark.parametrize("args,match", [
    (["a", "--fused", "f"], "at least two source images"),
    (["a", "missing", "--fused", "f"], "missing.png' does not exist"),
    (["a", "small", "--fused", "f"], "source '.*small.png' is 128x50, the first source is 128x128"),
    (["a", "b", "--fused", "small"], "--fused '.*small.png' is 128x50"),
    (["a", "b", "--fused", "f", "--reference", "small"], "--reference '.*small.png' is 128x50"),
    (["a", "b", "--fused", "missing"], "--fused: image '.*missing.png' does not exist"),
    (["a", "b", "--fused", "dir"], "--fused: image '.*dir' is a folder"),
    (["a", "b", "--fused", "f", "--reference", "dir"], "--reference: image '.*dir' is a folder"),
])
def test_bad_input_is_one_line_and_exit_2(files, tmp_path, capsys, args, match):
    paths, _ = files
    (tmp_path / "dir").mkdir()
    argv = ["metrics"] + [a if a.startswith("--") else str(paths.get(a, tmp_path / (a if a == "dir" else f"{a}.png")))
                          for a in args]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("texfuse: error:")
    import re

    assert re.search(match, err), err
