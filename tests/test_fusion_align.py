"""``fuse(align=...)``: misaligned captures registered to input 0 before fusing (issue 11, SPEC 12)."""

import json

import numpy as np
import pytest
from PIL import Image
from scipy import ndimage as ndi

import texfuse
from texfuse import TexfuseError, fuse
from texfuse.cli import main


def _multifocus(shift=(1.25, 2.5), size=256, sigma=3.0):
    """Truth, A (sharp left, blurred right) and B (the opposite) moved by ``shift`` (rows, columns)."""
    from skimage import data

    img = data.astronaut()[:size, :size]
    blur = np.stack([ndi.gaussian_filter(img[..., c].astype(float), sigma) for c in range(3)], -1)
    a = img.copy()
    a[:, size // 2:] = np.rint(blur[:, size // 2:]).astype(np.uint8)
    b = img.astype(float)
    b[:, :size // 2] = blur[:, :size // 2]
    moved = np.stack([ndi.shift(b[..., c], shift, order=3, mode="nearest") for c in range(3)], -1)
    return img, a, np.clip(np.rint(moved), 0, 255).astype(np.uint8), np.clip(np.rint(b), 0, 255).astype(np.uint8)


def _psnr(x, truth, margin=16):
    d = (x.astype(float) - truth)[margin:-margin, margin:-margin]
    return 10 * np.log10(255.0 ** 2 / np.mean(d * d))


def test_align_none_is_bit_equal_to_the_paper_mode():
    _, a, b, _ = _multifocus()
    plain, none = fuse([a, b]), fuse([a, b], align=None)
    for name in ("intermediate", "source_map", "labels", "dams", "choice", "contrast", "entropy", "fused"):
        assert np.array_equal(getattr(plain, name), getattr(none, name)), name
    assert np.array_equal(none.transforms, np.repeat(np.eye(3)[None], 2, axis=0)) and none.registration is None


@pytest.mark.parametrize("model", ["translation", "similarity", "affine", "homography"])
def test_a_misaligned_multifocus_pair_fuses_close_to_the_aligned_one(model):
    from texfuse.align import warp
    from texfuse.pixel_fusion import _prepare

    truth, a, moved, _ = _multifocus()
    aligned = fuse([a, moved], align=model)
    gray, colour = _prepare([a, moved])
    true = np.repeat(np.eye(3)[None], 2, axis=0)
    true[1][:2, 2] = [2.5, 1.25]
    _, colour_true, _ = warp(gray, colour, true)
    with_truth = fuse(list(colour_true))  # the same fusion with the true transform
    off = fuse([a, moved])
    assert _psnr(aligned.fused, truth) > _psnr(off.fused, truth) + 6
    assert abs(_psnr(aligned.fused, truth) - _psnr(with_truth.fused, truth)) < 0.5
    # transforms[1] maps a reference pixel to where input 1 was sampled: (x + 2.5, y + 1.25)
    np.testing.assert_allclose(aligned.transforms[1][:2, 2], [2.5, 1.25], atol=0.15)
    np.testing.assert_allclose(aligned.transforms[0], np.eye(3))
    assert aligned.registration["model"] == model and aligned.registration["residuals"][0] == 0
    assert "align" in aligned.timings


def test_pixels_outside_an_input_never_come_from_it():
    truth, a, moved, _ = _multifocus(shift=(0.0, 12.0))  # a reference pixel x is input 1's x + 12: none right of W - 13
    r = fuse([a, moved], align="translation", min_region=0)
    h, w = a.shape[:2]
    tx, ty = r.transforms[1][0, 2], r.transforms[1][1, 2]
    assert abs(tx - 12) < 0.2 and abs(ty) < 0.2
    x, y = np.meshgrid(np.arange(w), np.arange(h))
    outside = (x + tx > w - 1) | (y + ty > h - 1) | (y + ty < 0)  # reference pixels input 1 does not cover
    assert outside[:, -12:].all() and not outside[1:-1, :-13].any()  # (a sub-pixel ty may drop a border row)
    assert np.all(r.source_map[outside] == 0)
    k_map = r.choice[r.labels]
    assert np.all(k_map[outside] == 0) and (k_map[~outside] == 1).mean() > 0.3
    # regions are split where the covering inputs change: none holds pixels on both sides
    for region in range(r.count):
        inside = outside[r.labels == region]
        assert inside.all() or not inside.any()
    # the mean rule averages only the inputs that cover a pixel
    mean = fuse([a, moved], align="translation", pixel_rule="mean")
    assert np.array_equal(mean.intermediate[outside], a[outside])


def test_the_intermediates_are_in_the_reference_frame():
    _, a, moved, _ = _multifocus()
    r = fuse([a, moved], align="similarity")
    assert r.intermediate.shape == r.fused.shape == a.shape and r.labels.shape == a.shape[:2]


@pytest.mark.parametrize("value, message", [("rigid", "`align` must be one of translation, similarity, affine, "
                                                      "homography or none, got 'rigid'"),
                                            (3, "`align` must be one of")])
def test_bad_align_values(value, message):
    img = np.zeros((20, 20), np.uint8)
    with pytest.raises(TexfuseError, match=message):
        fuse([img, img], align=value)


def test_an_unrelated_input_is_an_error_naming_it(tmp_path):
    rng = np.random.default_rng(0)
    a = ndi.gaussian_filter(rng.random((64, 64)), 2)
    b = ndi.gaussian_filter(rng.random((64, 64)), 2)
    pa, pb = tmp_path / "a.png", tmp_path / "noise.png"
    for p, x in ((pa, a), (pb, b)):
        Image.fromarray(np.rint(255 * (x - x.min()) / np.ptp(x)).astype(np.uint8)).save(p)
    with pytest.raises(TexfuseError, match=r"`align`: input 1 \('.*noise.png'\) could not be registered"):
        fuse([pa, pb], align="similarity")


def test_cli_align_and_report(tmp_path, capsys):
    _, a, moved, _ = _multifocus(size=128)
    pa, pb = tmp_path / "a.png", tmp_path / "b.png"
    Image.fromarray(a).save(pa)
    Image.fromarray(moved).save(pb)
    out = tmp_path / "out"
    assert main(["run", str(pa), str(pb), "--primitive", "cube", "--size", "32x32", "-o", str(out), "-q",
                 "--align", "similarity"]) == 0
    report = json.loads((out / "report.json").read_text())
    assert report["parameters"]["fusion"]["align"] == "similarity"
    t = np.array(report["fusion"]["transforms"])
    assert t.shape == (2, 3, 3) and np.allclose(t[0], np.eye(3)) and abs(t[1][0][2] - 2.5) < 0.3
    assert len(report["fusion"]["registration"]["residuals"]) == 2
    assert main(["fuse", str(pa), str(pb), "-o", str(tmp_path / "f.png"), "--align", "sideways"]) == 2
    err = capsys.readouterr().err
    assert "`--align` must be one of translation" in err and err.count("\n") == 1
    cfg = tmp_path / "run.toml"
    cfg.write_text('[fusion]\nalign = "translation"\n')
    assert main(["fuse", str(pa), str(pb), "-o", str(tmp_path / "g.png")]) == 0  # fuse has no --config: default none
    assert texfuse.config.read_config(cfg)["align"] == "translation"
