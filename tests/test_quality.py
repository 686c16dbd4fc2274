"""The quality mode (texfuse.quality): kernels against slow references, known answers, tiny shapes, masks."""

import contextlib

import numpy as np
import pytest
from scipy import ndimage as ndi

from texfuse import TexfuseError
from texfuse import quality as Q
from texfuse._kernels import quality as K_
from texfuse.glcm import glcm_features
from texfuse.images import gray_u8
from texfuse.pixel_fusion import _prepare, gather

KEYS = {"intermediate", "source_map", "labels", "dams", "choice", "contrast", "entropy", "fused"}


class Timer:
    def __init__(self):
        self.names = []

    def __call__(self, name):
        self.names.append(name)
        return contextlib.nullcontext()


def run(images, valid=None, **options):
    gray, colour = _prepare(images)
    return Q.fuse_quality(gray, colour, valid, options=options, timed=Timer())


def multifocus(truth, part, sigma):
    """Input k sharp where part == k, blurred (Gaussian, per channel) elsewhere; uint8."""
    f = truth.astype(np.float64)
    soft = ndi.gaussian_filter(f, (sigma, sigma, 0)[:f.ndim], mode="reflect")
    out = []
    for k in range(part.max() + 1):
        m = (part == k) if f.ndim == 2 else (part == k)[..., None]
        out.append(np.clip(np.rint(np.where(m, f, soft)), 0, 255).astype(np.uint8))
    return out


@pytest.fixture(scope="module")
def photo():
    from skimage import data

    return data.astronaut()[64:256, 128:320].copy()  # 192 x 192 RGB


# --------------------------------------------------------------------------- the blur


@pytest.mark.parametrize("shape", [(1, 1), (1, 7), (9, 1), (3, 4), (40, 31)])
@pytest.mark.parametrize("sigma", [0.5, 2.0, 5.0])
def test_blur_equals_scipy_gaussian_filter(shape, sigma):
    img = np.random.default_rng(0).random(shape) * 255
    want = ndi.gaussian_filter(img, sigma, mode="reflect")
    np.testing.assert_allclose(Q.blur(img, sigma), want, rtol=0, atol=2e-4)
    rows = np.array([0, shape[0] - 1, shape[0] // 2], dtype=np.int64)
    np.testing.assert_allclose(Q.blur(img, sigma, rows), want[rows], rtol=0, atol=2e-4)


def test_blur_on_threads_equals_one_call():
    img = np.random.default_rng(1).random((700, 400)) * 255  # over SERIAL_PIXELS: bands of rows on the pool
    np.testing.assert_allclose(Q.blur(img, 1.7), ndi.gaussian_filter(img, 1.7, mode="reflect"), atol=2e-4)


def test_reflect_index_is_scipys():
    for n in (1, 2, 5):
        pad = 3 * n + 2  # several periods on each side
        idx = np.array([K_.reflect(i, n) for i in range(-pad, n + pad)])
        np.testing.assert_array_equal(idx, np.pad(np.arange(n), pad, mode="symmetric"))


def test_blur_cost_against_numpy():
    rng = np.random.default_rng(2)
    gray = rng.random((3, 20, 30)) * 255
    rows = np.array([0, 7, 19], dtype=np.int64)
    b = np.stack([ndi.gaussian_filter(g, 1.3, mode="reflect") for g in gray])
    cost = np.stack([sum((gray[m] - b[k]) ** 2 for m in range(3) if m != k) for k in range(3)]).min(axis=0)
    assert Q.blur_cost(gray, 1.3, rows) == pytest.approx(cost[rows].mean(), rel=1e-9)
    valid = np.ones(gray.shape, bool)
    valid[2, 7, :10] = False  # those pixels are left out
    keep = np.ones((3, 30), bool)
    keep[1, :10] = False
    assert Q.blur_cost(gray, 1.3, rows, valid) == pytest.approx(cost[rows][keep].mean(), rel=1e-9)


@pytest.mark.parametrize("sigma", [1.2, 2.0, 3.3])
def test_estimate_blur_finds_the_scale(photo, sigma):
    h, w = photo.shape[:2]
    part = (np.arange(w)[None, :] > w // 3).repeat(h, 0).astype(int)
    gray, _ = _prepare(multifocus(photo, part, sigma))
    assert Q.estimate_blur(gray) == pytest.approx(sigma, rel=0.02)


# --------------------------------------------------------------------------- the decision


def _decide_reference(gray, predicted, valid, tau, fine):
    """One decision pass written with NumPy (module docstring, step 2)."""
    K, H, W = gray.shape
    e = (gray - predicted[None]) ** 2
    e_valid = np.where(valid, e, 0.0)
    box = np.stack([ndi.correlate(x, np.ones((3, 3)), mode="constant") for x in e_valid])
    out = np.empty((H, W), np.int32)
    for i in range(H):
        for j in range(W):
            ks = [k for k in range(K) if valid[k, i, j]]
            order = sorted(ks, key=lambda k: (-e[k, i, j], k))
            first = e[order[0], i, j]
            second = e[order[1], i, j] if len(order) > 1 else -1.0
            if fine and (len(order) == 1 or first - second > tau):
                out[i, j] = order[0]
            else:
                out[i, j] = min(ks, key=lambda k: (-box[k, i, j], k))
    return out


@pytest.mark.parametrize("fine", [False, True])
@pytest.mark.parametrize("masked", [False, True])
def test_decide_kernel_against_reference(fine, masked):
    rng = np.random.default_rng(3)
    K, H, W = 3, 11, 13
    gray = np.rint(rng.random((K, H, W)) * 8) * 16.0  # many ties
    predicted = (rng.random((H, W)) * 128).astype(np.float32)
    valid = np.ones((K, H, W), bool)
    if masked:
        valid[1:] = rng.random((K - 1, H, W)) > 0.4
    out = np.full((H, W), -1, np.int32)
    composite = np.zeros((H, W), np.float32)
    K_.decide(0, H, gray, predicted, valid, masked, 50.0, fine, out, composite)
    np.testing.assert_array_equal(out, _decide_reference(gray, predicted.astype(np.float64), valid, 50.0, fine))
    np.testing.assert_array_equal(composite, np.take_along_axis(gray, out[None].astype(np.intp), 0)[0])


@pytest.mark.parametrize("sigma", [2.0, 3.0])
@pytest.mark.parametrize("k3", [False, True])
def test_multifocus_case_is_nearly_exact(photo, sigma, k3):
    h, w = photo.shape[:2]
    y, x = np.mgrid[0:h, 0:w]
    part = (np.arctan2(y - h / 2, x - w / 2) > 0.3).astype(int)
    if k3:
        part[(x - 60) ** 2 + (y - 130) ** 2 < 40 ** 2] = 2
    images = multifocus(photo, part, sigma)
    r = run(images)
    right = (r["source_map"] == part) | np.all(images[0] == images[1], axis=-1)
    assert right.mean() > 0.99
    err = np.abs(r["fused"].astype(int) - photo.astype(int))
    mse = np.mean(err.astype(float) ** 2)
    assert 10 * np.log10(255 ** 2 / mse) > 55  # GFF scores about 45 dB on such cases
    assert r["quality"]["sigma"] == pytest.approx(sigma, rel=0.02)


def test_result_fields_keep_their_meaning(photo):
    h, w = photo.shape[:2]
    part = (np.arange(w)[None, :] > 70).repeat(h, 0).astype(int)
    images = multifocus(photo, part, 2.0)
    gray, colour = _prepare(images)
    timer = Timer()
    r = Q.fuse_quality(gray, colour, None, options={"min_region": 20, "angles": (0.0, np.pi / 2)}, timed=timer)
    assert KEYS <= set(r)
    assert {"pixel fusion", "segmentation", "glcm", "region choice"} <= set(timer.names)
    R = r["choice"].shape[0]
    assert r["labels"].dtype == np.int32 and r["labels"].min() == 0 and r["labels"].max() == R - 1
    assert np.bincount(r["labels"].ravel()).min() > 0  # every label used
    assert r["choice"].dtype == np.int64 and r["source_map"].dtype == np.int32
    assert r["dams"].dtype == np.bool_ and r["dams"].shape == (h, w)
    # every region takes all its pixels from its chosen input
    np.testing.assert_array_equal(r["choice"][r["labels"]], r["source_map"])
    np.testing.assert_array_equal(r["fused"], gather(colour, r["labels"], r["choice"]))
    np.testing.assert_array_equal(r["intermediate"], gather(colour, r["source_map"]))
    # first pixels of the regions come in raster order
    first = np.unique(r["labels"].ravel(), return_index=True)[1]
    assert (np.diff(first) > 0).all()
    # the features are the paper's GLCM features of those regions
    for k in range(2):
        f = glcm_features(gray_u8(gray[k]), r["labels"], 256, (1,), (0.0, np.pi / 2))
        np.testing.assert_allclose(r["contrast"][k], f.contrast, rtol=1e-12)
        np.testing.assert_allclose(r["entropy"][k], f.entropy, rtol=1e-12)


def test_two_copies_give_the_image_back(photo):
    r = run([photo, photo.copy()])
    np.testing.assert_array_equal(r["fused"], photo)


@pytest.mark.parametrize("shape", [(1, 1), (1, 9), (9, 1), (2, 2), (3, 5)])
@pytest.mark.parametrize("K", [2, 3])
def test_tiny_shapes(shape, K):
    rng = np.random.default_rng(4)
    images = [rng.integers(0, 256, shape, dtype=np.uint8) for _ in range(K)]
    r = run(images)
    assert r["fused"].shape == shape + (3,) and r["labels"].shape == shape
    src = r["source_map"]
    assert src.min() >= 0 and src.max() < K
    stack = np.stack(images)
    np.testing.assert_array_equal(r["fused"][..., 0], np.take_along_axis(stack, src[None], 0)[0])
    assert r["contrast"].shape == r["entropy"].shape == (K, r["choice"].shape[0])


@pytest.mark.parametrize("colour", [False, True])
def test_constant_images(colour):
    shape = (16, 12, 3) if colour else (16, 12)
    a, b = np.full(shape, 40, np.uint8), np.full(shape, 200, np.uint8)
    r = run([a, b, a])
    assert r["fused"].shape == (16, 12, 3)
    assert set(np.unique(r["fused"])) <= {40, 200}
    r = run([a, a.copy()])
    np.testing.assert_array_equal(r["fused"], np.dstack([a] * 3) if not colour else a)


def test_uint16_and_gray_inputs(photo):
    g = photo[..., 1].astype(np.uint16) * 257
    r = run([g, g])
    np.testing.assert_array_equal(r["fused"], np.dstack([photo[..., 1]] * 3))


def test_invalid_pixels_never_take_that_input(photo):
    h, w = photo.shape[:2]
    part = np.zeros((h, w), int)
    part[:, w // 2:] = 1
    part[40:90, 20:70] = 2
    images = multifocus(photo, part, 2.0)
    valid = np.ones((3, h, w), bool)
    valid[1, :, : w // 3] = False          # input 1 has no data on its left third ...
    valid[2, 60:, :] = False               # ... input 2 none below row 60 (half its sharp patch)
    images[1][~valid[1]] = 255             # and holds garbage there
    images[2][~valid[2]] = 0
    r = run(images, valid)
    src = r["source_map"]
    chosen_valid = np.take_along_axis(valid, src[None].astype(np.intp), 0)[0]
    assert chosen_valid.all()
    # where input 2 is sharp and valid it is still found
    assert (src[45:58, 25:65] == 2).mean() > 0.95
    with pytest.raises(TexfuseError, match=r"`valid\[0\]`"):
        bad = valid.copy()
        bad[0, 0, 0] = False
        run(images, bad)
    with pytest.raises(TexfuseError, match="`valid` must be"):
        run(images, valid[:2])


def test_options_are_read_and_checked(photo):
    h, w = photo.shape[:2]
    part = (np.arange(w)[None, :] > 90).repeat(h, 0).astype(int)
    images = multifocus(photo, part, 2.0)
    r = run(images, blur_sigma=2.0, confidence=0.0)
    assert r["quality"]["sigma"] == 2.0 and r["quality"]["tau"] == Q.TAU_FLOOR
    feathered = run(images, feather=2.0)
    assert not np.array_equal(feathered["fused"], feathered["intermediate"])
    np.testing.assert_array_equal(feathered["intermediate"], run(images)["intermediate"])
    for name, value in (("confidence", -1), ("confidence", "x"), ("blur_sigma", 0.0), ("blur_sigma", True)):
        with pytest.raises(TexfuseError, match=f"`{name}`"):
            run(images, **{name: value})


def test_inputs_not_modified(photo):
    h, w = photo.shape[:2]
    images = multifocus(photo, (np.arange(w)[None, :] > 90).repeat(h, 0).astype(int), 2.0)
    gray, colour = _prepare(images)
    g0, c0 = gray.copy(), colour.copy()
    Q.fuse_quality(gray, colour, None, options={}, timed=Timer())
    np.testing.assert_array_equal(gray, g0)
    np.testing.assert_array_equal(colour, c0)


def test_fuse_mode_quality_is_the_quality_stages_and_reports_its_estimates():
    """``fuse(mode="quality")`` runs ``fuse_quality`` on the prepared stacks; the result says what it estimated."""
    import contextlib

    from texfuse import fuse
    from texfuse.pixel_fusion import _prepare
    from texfuse.quality import fuse_quality

    truth, a, b = _make_pair()
    r = fuse([a, b], mode="quality")
    gray, colour = _prepare([a, b])
    direct = fuse_quality(gray, colour, options={}, timed=lambda name: contextlib.nullcontext())
    for name in ("intermediate", "source_map", "labels", "choice", "fused"):
        assert np.array_equal(getattr(r, name), direct[name]), name
    assert r.params["mode"] == "quality" and r.quality["sigma"] > 0
    assert set(r.timings) >= {"prepare", "pixel fusion", "segmentation", "glcm", "region choice", "total"}


def _make_pair():
    from scipy import ndimage as ndi
    from skimage import data

    img = data.camera()[:128, :128]
    blur = np.rint(ndi.gaussian_filter(img.astype(float), 2.5)).astype(np.uint8)
    a, b = img.copy(), img.copy()
    a[:, 64:] = blur[:, 64:]
    b[:, :64] = blur[:, :64]
    return img, a, b
