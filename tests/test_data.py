"""The built-in sample data: scikit-image's photographs, read without importing what the demo does not need."""

import subprocess
import sys

import numpy as np
import pytest
from skimage import data as skdata

from texfuse import TexfuseError
from texfuse.data import PHOTOS, _bundled_png, demo_images, focus_stack, photo


@pytest.mark.parametrize("name", PHOTOS)
def test_photo_equals_scikit_image(name):
    theirs = getattr(skdata, name)()
    direct = _bundled_png(name)
    if direct is not None:  # read with Pillow: the same pixels as scikit-image's loader
        assert direct.dtype == theirs.dtype and np.array_equal(direct, theirs)
    ours = photo(name, size=None)
    side = min(theirs.shape[:2])
    top, left = (theirs.shape[0] - side) // 2, (theirs.shape[1] - side) // 2
    crop = theirs[top:top + side, left:left + side]
    expected = np.repeat(crop[:, :, None], 3, axis=2) if crop.ndim == 2 else crop[:, :, :3]
    assert ours.shape == (side, side, 3) and np.array_equal(ours, expected)


def test_photo_resized_and_bad_name():
    assert photo("coffee", 64).shape == (64, 64, 3)
    with pytest.raises(TexfuseError, match="`name` must be one of"):
        photo("moon")


def test_focus_stack_bands():
    """Capture k equals the photograph in its own band and is blurred far from it."""
    img = photo("astronaut", 96)
    stack = focus_stack(img, 3)
    assert len(stack) == 3
    assert np.array_equal(stack[0][:, 5:25], img[:, 5:25])  # band 0 is columns 0..31, sharp away from its edge
    assert not np.array_equal(stack[2][:, 5:25], img[:, 5:25])


def test_demo_start_up_imports_neither_trimesh_nor_scikit_image():
    """The demo's data and torus are made without importing trimesh or scikit-image (0.7-1 s of imports)."""
    code = ("import sys; from texfuse.data import demo_images; from texfuse.mesh import primitive; "
            "demo_images(); primitive('torus'); "
            "print(sorted({m.split('.')[0] for m in sys.modules} & {'trimesh', 'skimage'}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
    assert demo_images(64)[0].shape == (64, 64, 3)


@pytest.mark.parametrize("shape", [(64, 48, 3), (5, 7, 3), (3, 40), (40, 2), (1, 1, 3)])
@pytest.mark.parametrize("sigma", [4.0, 1.3, 0.6, 9.0])
def test_focus_stack_blur_equals_scipy_gaussian_filter(shape, sigma):
    from scipy.ndimage import gaussian_filter

    from texfuse.data import _gaussian_filter

    img = (np.random.default_rng(len(shape) * 100 + shape[0]).random(shape) * 255).astype(np.float32)
    want = gaussian_filter(img, (sigma, sigma, 0) if img.ndim == 3 else sigma)
    got = _gaussian_filter(img, sigma)
    assert got.dtype == np.float32 and got.flags.c_contiguous
    np.testing.assert_array_equal(got, want)  # bit for bit, borders (and lines shorter than the taps) included
