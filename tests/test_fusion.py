import numpy as np
import pytest
from PIL import Image

import reference
from texfuse import FusionResult, TexfuseError, fuse, glcm_features, segment, variance_fuse
from texfuse.images import gray_u8, to_gray


def _focus_pair():
    """Two captures of one photo, each sharp on one half and blurred on the other."""
    from scipy.ndimage import gaussian_filter
    from skimage import data

    img = data.astronaut()[::2, ::2]  # 256 x 256
    blur = np.clip(np.rint(gaussian_filter(img.astype(float), (4, 4, 0))), 0, 255).astype(np.uint8)
    left, right = img.copy(), img.copy()
    left[:, 128:] = blur[:, 128:]
    right[:, :128] = blur[:, :128]
    return img, left, right


def test_fuse_result_is_consistent_with_the_stages():
    _, a, b = _focus_pair()
    r = fuse([a, b])
    assert isinstance(r, FusionResult)
    H, W = a.shape[:2]
    assert r.intermediate.shape == (H, W, 3) and r.fused.shape == (H, W, 3) and r.fused.dtype == np.uint8
    assert r.labels.shape == (H, W) and r.labels.dtype == np.int32 and r.dams.dtype == bool
    assert r.contrast.shape == r.entropy.shape == (2, r.count) and r.choice.shape == (r.count,)
    assert set(r.timings) >= {"pixel fusion", "segmentation", "glcm", "region choice", "total"}
    # each stage again, through the public functions
    inter, src = variance_fuse([a, b])
    assert np.array_equal(inter, r.intermediate) and np.array_equal(src, r.source_map)
    seg = segment(to_gray(inter))
    assert np.array_equal(seg.labels, r.labels)
    for k, img in enumerate((a, b)):
        f = glcm_features(gray_u8(to_gray(img)), r.labels)
        np.testing.assert_array_equal(f.contrast, r.contrast[k])
        np.testing.assert_array_equal(f.entropy, r.entropy[k])
    # every region's pixels come from its chosen input
    k_map = r.choice[r.labels]
    for k, img in enumerate((a, b)):
        assert np.array_equal(r.fused[k_map == k], img[k_map == k])


def test_fuse_picks_the_sharp_half():
    img, a, b = _focus_pair()
    r = fuse([a, b])
    k_map = r.choice[r.labels]
    # well inside each half the sharp input wins for nearly every pixel
    assert (k_map[:, :100] == 0).mean() > 0.9
    assert (k_map[:, 156:] == 1).mean() > 0.9
    # and the fused texture is closer to the all-sharp photo than either input
    err = lambda x: np.abs(x.astype(float) - img).mean()  # noqa: E731
    assert err(r.fused) < 0.6 * min(err(a), err(b))


def test_fuse_glcm_matches_scikit_image_per_region():
    _, a, b = _focus_pair()
    r = fuse([a[:96, :96], b[:96, :96]], min_region=10)
    for k, img in enumerate((a[:96, :96], b[:96, :96])):
        g = gray_u8(to_gray(img))
        for reg in range(r.count):
            c, e = reference.glcm_region(g, r.labels == reg)
            assert r.contrast[k, reg] == pytest.approx(c, rel=1e-12, abs=1e-12)
            assert r.entropy[k, reg] == pytest.approx(e, rel=1e-12, abs=1e-12)


def test_fuse_from_paths_16_bit_and_rgba(tmp_path):
    _, a, b = _focus_pair()
    pa, pb = tmp_path / "a.png", tmp_path / "b.tif"
    Image.fromarray(np.dstack([a, np.full(a.shape[:2], 128, np.uint8)])).save(pa)  # RGBA
    b16 = (to_gray(b) * 257).round().astype(np.uint16)
    Image.fromarray(b16).save(pb)  # 16-bit gray
    r = fuse([pa, pb])
    ref = fuse([a, b16])  # the same images in memory: alpha dropped, 16 bits kept
    assert np.array_equal(r.labels, ref.labels) and np.array_equal(r.fused, ref.fused)
    k_map = r.choice[r.labels]
    assert (k_map == 0).mean() > 0.3 and (k_map == 1).mean() > 0.3
    assert np.array_equal(r.fused[k_map == 0], a[k_map == 0])  # the RGB of the RGBA input
    b8 = np.repeat(np.rint(b16 / 257.0).astype(np.uint8)[:, :, None], 3, axis=2)  # gray, 16-bit / 257
    assert np.array_equal(r.fused[k_map == 1], b8[k_map == 1])
    # the decisions use the 16-bit gray at full precision: the same as its float gray
    np.testing.assert_allclose(to_gray(b16), b16 / 257.0)


def test_constant_images_one_region_and_single_image():
    c = np.full((20, 30, 3), 99, np.uint8)
    r = fuse([c, c])
    assert r.count == 1 and r.choice.tolist() == [0] and np.array_equal(r.fused, c)
    one = fuse([c], allow_single=True)
    assert np.array_equal(one.fused, c)
    px = fuse([np.array([[5]], np.uint8), np.array([[6]], np.uint8)])
    assert px.count == 1 and px.contrast.tolist() == [[0.0], [0.0]]


def test_inputs_not_modified():
    _, a, b = _focus_pair()
    ca, cb = a.copy(), b.copy()
    fuse([a, b], feather=1.5)
    assert np.array_equal(a, ca) and np.array_equal(b, cb)


def test_bad_parameters():
    _, a, b = _focus_pair()
    with pytest.raises(TexfuseError, match="`confidence` must be a finite number in 0..1000000, got -1"):
        fuse([a, b], mode="quality", confidence=-1)
    with pytest.raises(TexfuseError, match="`mode`"):
        fuse([a, b], mode="best")
    with pytest.raises(TexfuseError, match="`pixel_rule`"):
        fuse([a, b], pixel_rule="median")
    with pytest.raises(TexfuseError, match="`feather`"):
        fuse([a, b], feather=-1)
    with pytest.raises(TexfuseError, match="only one"):
        fuse([a])
    with pytest.raises(TexfuseError, match="differ in size"):
        fuse([a, b[:10]])
