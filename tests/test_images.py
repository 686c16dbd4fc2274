import logging

import numpy as np
import pytest
from PIL import Image

from texfuse import TexfuseError, load_images, to_gray
from texfuse.images import as_image, gray_u8, to_rgb8


def _save(path, arr, **kw):
    Image.fromarray(arr, **kw).save(path)
    return path


@pytest.fixture
def rgb(tmp_path):
    rng = np.random.default_rng(0)
    a = rng.integers(0, 256, (12, 10, 3), dtype=np.uint8)
    return _save(tmp_path / "a.png", a), a


def test_to_gray_bt601_hand_worked():
    img = np.array([[[255, 0, 0], [0, 255, 0], [0, 0, 255], [10, 20, 30]]], dtype=np.uint8)
    np.testing.assert_allclose(to_gray(img)[0], [76.245, 149.685, 29.07, 0.299 * 10 + 0.587 * 20 + 0.114 * 30])
    assert to_gray(img).dtype == np.float64


def test_to_gray_16_bit_is_divided_by_257():
    img = np.array([[[65535, 65535, 65535], [257, 514, 771]]], dtype=np.uint16)
    np.testing.assert_allclose(to_gray(img)[0], [255.0, 0.299 * 1 + 0.587 * 2 + 0.114 * 3])
    np.testing.assert_allclose(to_gray(np.array([[514]], np.uint16)), [[2.0]])


def test_to_gray_matches_numpy_formula_bitwise():
    rng = np.random.default_rng(1)
    x = rng.integers(0, 256, (31, 17, 3), dtype=np.uint8)
    ref = 0.299 * x[..., 0].astype(float) + 0.587 * x[..., 1].astype(float) + 0.114 * x[..., 2].astype(float)
    assert np.array_equal(to_gray(x), ref)


def test_gray_u8_rounds_and_clips():
    assert gray_u8(np.array([[0.4, 0.5, 1.5, 254.6, 300.0, -3.0]])).tolist() == [[0, 0, 2, 255, 255, 0]]


def test_load_rgb_gray_and_16_bit(tmp_path, rgb):
    path, a = rgb
    g = (np.arange(120, dtype=np.uint16).reshape(12, 10) * 500)
    p16 = tmp_path / "g16.png"
    Image.fromarray(g).save(p16)
    pg = _save(tmp_path / "g.png", a[:, :, 0])
    images = load_images([path, pg, p16])
    assert np.array_equal(images[0], a)
    assert images[1].shape == (12, 10) and images[1].dtype == np.uint8
    assert images[2].dtype == np.uint16 and np.array_equal(images[2], g)


def test_rgba_alpha_is_dropped_and_logged(tmp_path, rgb, caplog):
    path, a = rgb
    rgba = np.dstack([a, np.full(a.shape[:2], 7, np.uint8)])
    p = _save(tmp_path / "rgba.png", rgba)
    with caplog.at_level(logging.INFO, logger="texfuse"):
        images = load_images([path, p])
    assert np.array_equal(images[1], a)
    assert "alpha" in caplog.text


def test_the_same_picture_twice_is_a_warning(tmp_path, rgb, caplog):
    path, a = rgb
    copy = _save(tmp_path / "copy.png", a)
    other = a.copy()
    other[-1, -1, 2] ^= 1  # one bit differs, in the last row
    changed = _save(tmp_path / "changed.png", other)
    with caplog.at_level(logging.WARNING, logger="texfuse"):
        load_images([path, changed])
    assert caplog.text == ""
    with caplog.at_level(logging.WARNING, logger="texfuse"):
        load_images([path, changed, copy, path])
    assert caplog.text.count("the same picture") == 2  # each repeat once, against the first it equals
    assert f"images '{path}' and '{copy}' are the same picture" in caplog.text
    assert f"images '{path}' and '{path}' are the same picture" in caplog.text


def test_sizes_differ_names_every_file(tmp_path, rgb):
    path, a = rgb
    other = _save(tmp_path / "small.png", a[:5, :4])
    with pytest.raises(TexfuseError, match=r"a.png' 10x12.*small.png' 4x5"):
        load_images([path, other])
    images = load_images([path, other], resize=True)
    assert images[1].shape == a.shape and images[1].dtype == np.uint8


def test_fewer_than_two(tmp_path, rgb):
    path, a = rgb
    with pytest.raises(TexfuseError, match="only one image"):
        load_images([path])
    with pytest.raises(TexfuseError, match="no images"):
        load_images([])
    assert len(load_images([path], allow_single=True)) == 1


@pytest.mark.parametrize("content, match", [
    (b"", "not a readable image"),
    (b"this is not an image at all", "not a readable image"),
])
def test_unreadable(tmp_path, rgb, content, match):
    bad = tmp_path / "bad.png"
    bad.write_bytes(content)
    with pytest.raises(TexfuseError, match=f"bad.png.*{match}"):
        load_images([rgb[0], bad])


def test_truncated_file(tmp_path, rgb):
    data = rgb[0].read_bytes()
    bad = tmp_path / "cut.png"
    bad.write_bytes(data[: len(data) // 2])
    with pytest.raises(TexfuseError, match="cut.png"):
        load_images([rgb[0], bad])


def test_missing_and_folder(tmp_path, rgb):
    with pytest.raises(TexfuseError, match="does not exist"):
        load_images([rgb[0], tmp_path / "nope.png"])
    with pytest.raises(TexfuseError, match="is a folder"):
        load_images([rgb[0], tmp_path])


def test_inputs_not_modified_on_disk(tmp_path, rgb):
    before = rgb[0].read_bytes()
    load_images([rgb[0], rgb[0]])
    assert rgb[0].read_bytes() == before


def test_as_image_checks():
    with pytest.raises(TexfuseError, match="empty"):
        as_image(np.zeros((0, 4), np.uint8))
    with pytest.raises(TexfuseError, match="shape"):
        as_image(np.zeros((4, 4, 2), np.uint8))
    with pytest.raises(TexfuseError, match="NaN"):
        as_image(np.full((2, 2), np.nan))
    assert as_image(np.zeros((3, 3, 4), np.uint8)).shape == (3, 3, 3)
    assert to_rgb8(np.array([[65535]], np.uint16)).tolist() == [[[255, 255, 255]]]
