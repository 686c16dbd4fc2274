"""texfuse.baselines: each comparison method on cases whose answer is known."""

import numpy as np
import pytest
from scipy import ndimage as ndi

from texfuse import TexfuseError, baselines
from texfuse.metrics import psnr

METHODS = [baselines.average, baselines.maximum, baselines.laplacian_pyramid, baselines.dwt, baselines.gff]


@pytest.fixture(scope="module")
def photo():
    from skimage import data

    return data.astronaut()[100:228, 150:278].copy()  # 128 x 128 RGB


def _half_sharp(photo, sigma=2.0):
    """A sharp on the left half, B on the right; the truth is ``photo``."""
    soft = np.clip(np.rint(ndi.gaussian_filter(photo.astype(float), (sigma, sigma, 0))), 0, 255).astype(np.uint8)
    a, b = photo.copy(), photo.copy()
    w = photo.shape[1] // 2
    a[:, w:] = soft[:, w:]
    b[:, :w] = soft[:, :w]
    return a, b


@pytest.mark.parametrize("method", METHODS, ids=lambda m: m.__name__)
def test_two_copies_give_the_image_back(method, photo):
    a = photo.copy()
    out = method([photo, photo])
    assert out.dtype == np.uint8 and out.shape == photo.shape
    np.testing.assert_array_equal(out, photo)
    np.testing.assert_array_equal(photo, a)  # inputs not modified


@pytest.mark.parametrize("method", METHODS, ids=lambda m: m.__name__)
def test_gray_and_three_inputs(method, photo):
    g = photo[..., 1]
    out = method([g, g, g])
    assert out.shape == photo.shape
    np.testing.assert_array_equal(out, np.dstack([g] * 3))


def test_average_and_maximum_by_hand():
    a = np.array([[0, 200], [10, 10]], np.uint8)
    b = np.array([[100, 100], [11, 9]], np.uint8)
    np.testing.assert_array_equal(baselines.average([a, b])[..., 0], [[50, 150], [10, 10]])  # rint(10.5) = 10
    np.testing.assert_array_equal(baselines.maximum([a, b])[..., 0], [[100, 200], [11, 10]])
    # colour comes whole from the input with the larger gray value
    red = np.zeros((1, 1, 3), np.uint8); red[..., 0] = 255   # gray 76.2
    green = np.zeros((1, 1, 3), np.uint8); green[..., 1] = 200  # gray 117.4
    np.testing.assert_array_equal(baselines.maximum([red, green]), green)


@pytest.mark.parametrize("method,floor", [(baselines.laplacian_pyramid, 34.0), (baselines.dwt, 30.0),
                                          (baselines.gff, 34.0)], ids=["laplacian", "dwt", "gff"])
def test_half_sharp_pair_takes_the_sharp_halves(method, floor, photo):
    a, b = _half_sharp(photo)
    out = method([a, b])
    w = photo.shape[1] // 2
    # away from the focus boundary the result is the sharp input
    far = np.r_[0:w - 12, w + 12:photo.shape[1]]
    assert psnr(photo[:, far], out[:, far]) > floor
    # and it is much closer to the truth than either input or their mean
    assert psnr(photo, out) > max(psnr(photo, a), psnr(photo, baselines.average([a, b]))) + 5


def test_laplacian_pyramid_levels_and_tiny_images():
    rng = np.random.default_rng(0)
    a = rng.integers(0, 256, (1, 1), dtype=np.uint8)
    np.testing.assert_array_equal(baselines.laplacian_pyramid([a, a])[..., 0], a)
    x = rng.integers(0, 256, (37, 53, 3), dtype=np.uint8)
    y = rng.integers(0, 256, (37, 53, 3), dtype=np.uint8)
    # no band level: the mean of the inputs
    np.testing.assert_array_equal(baselines.laplacian_pyramid([x, y], levels=0), baselines.average([x, y]))
    assert baselines.laplacian_pyramid([x, y]).shape == (37, 53, 3)


def test_dwt_odd_sizes_and_bad_wavelet():
    rng = np.random.default_rng(1)
    x = rng.integers(0, 256, (33, 47, 3), dtype=np.uint8)
    np.testing.assert_array_equal(baselines.dwt([x, x]), x)
    with pytest.raises(TexfuseError, match="`wavelet`"):
        baselines.dwt([x, x], wavelet="nope")


def test_box_mean_is_the_clipped_window_mean():
    rng = np.random.default_rng(2)
    img = rng.random((9, 13))
    r = 2
    ref = np.empty_like(img)
    for i in range(9):
        for j in range(13):
            ref[i, j] = img[max(0, i - r):i + r + 1, max(0, j - r):j + r + 1].mean()
    np.testing.assert_allclose(baselines.box_mean(img, r), ref, rtol=1e-12, atol=1e-12)


def _guided_reference(I, p, r, eps):
    """He et al.'s guided filter, written out window by window (their eq. 7-8)."""
    H, W = I.shape
    a = np.empty_like(I)
    b = np.empty_like(I)
    for i in range(H):
        for j in range(W):
            wi = I[max(0, i - r):i + r + 1, max(0, j - r):j + r + 1]
            wp = p[max(0, i - r):i + r + 1, max(0, j - r):j + r + 1]
            mu, pm = wi.mean(), wp.mean()
            a[i, j] = ((wi * wp).mean() - mu * pm) / (wi.var() + eps)
            b[i, j] = pm - a[i, j] * mu
    q = np.empty_like(I)
    for i in range(H):
        for j in range(W):
            sl = (slice(max(0, i - r), i + r + 1), slice(max(0, j - r), j + r + 1))
            q[i, j] = a[sl].mean() * I[i, j] + b[sl].mean()
    return q


@pytest.mark.parametrize("r,eps", [(1, 1e-3), (3, 0.1), (7, 1e-6)])
def test_guided_filter_against_the_window_by_window_formula(r, eps):
    rng = np.random.default_rng(3)
    I = rng.random((12, 17))
    p = (rng.random((12, 17)) > 0.5).astype(float)
    np.testing.assert_allclose(baselines.guided_filter(I, p, r, eps), _guided_reference(I, p, r, eps),
                               rtol=1e-9, atol=1e-9)


def test_guided_filter_keeps_a_constant_and_follows_the_guide():
    I = np.tile(np.r_[np.zeros(8), np.ones(8)], (6, 1))
    np.testing.assert_allclose(baselines.guided_filter(I, np.full_like(I, 0.3), 3, 1e-4), 0.3, atol=1e-12)
    # with a tiny eps the output follows the guide: p = guide gives it back
    np.testing.assert_allclose(baselines.guided_filter(I, I, 2, 1e-9), I, atol=1e-6)


@pytest.mark.parametrize("method", METHODS, ids=lambda m: m.__name__)
def test_bad_input_is_a_texfuse_error(method):
    with pytest.raises(TexfuseError, match="only one image"):
        method([np.zeros((4, 4), np.uint8)])
    with pytest.raises(TexfuseError, match="differ in size"):
        method([np.zeros((4, 4), np.uint8), np.zeros((4, 5), np.uint8)])
