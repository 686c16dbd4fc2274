"""UV projections: the box projection at the cover scale that unmatched charts get."""

import numpy as np
import pytest

from texfuse.mesh import primitive
from texfuse.projections import box_texels, cover_texels


def _plane(segments):
    plane = primitive("plane", size=2.0, segments=segments)  # z = 0, normal +z, [-1, 1]^2
    corners = plane.vertices[plane.faces]
    return corners, np.tile([0.0, 0.0, 1.0], (len(corners), 1))


def test_cover_texels_centre_the_mesh_and_keep_the_scale():
    corners, normal = _plane(2)
    tex, fitted = cover_texels(corners, normal, np.zeros(len(corners), np.int64), 0.05, 64, 96)
    assert fitted.size == 0
    # 2 world units at 0.05 per texel: 40 texels, centred on (48, 32); +z projects (x, y)
    assert np.allclose(tex.reshape(-1, 2).min(axis=0), [28, 12]) and np.allclose(tex.reshape(-1, 2).max(axis=0),
                                                                                  [68, 52])
    assert np.allclose(tex, corners[..., :2] / 0.05 + [48, 32])


def test_cover_texels_move_charts_outside_by_whole_textures():
    corners, normal = _plane(8)  # 128 faces, each its own chart; 2 / 0.02 = 100 texels: too wide for 64 x 96
    chart = np.arange(len(corners))
    tex, fitted = cover_texels(corners, normal, chart, 0.02, 64, 96)
    assert fitted.size == 0
    plain = corners[..., :2] / 0.02 + [48, 32]
    inside = np.all((plain >= 0) & (plain <= [96, 64]), axis=(1, 2))
    assert 0 < inside.sum() < len(corners)
    assert np.array_equal(tex[inside], plain[inside])  # charts inside stay put: neighbours stay continuous
    shift = tex[~inside] - plain[~inside]
    assert np.allclose(shift, shift[:, :1])  # each chart moves as a whole, without scaling
    assert np.all((tex >= 0) & (tex <= [96, 64]))
    lo, hi, size = plain[~inside].min(axis=1), plain[~inside].max(axis=1), np.array([96.0, 64.0])
    shift = shift[:, 0]
    out = (hi <= 0) | (lo >= size)  # wholly outside along an axis: moved by whole texture sizes
    assert out.any() and np.allclose(np.round(shift[out] / np.broadcast_to(size, shift.shape)[out])
                                     * np.broadcast_to(size, shift.shape)[out], shift[out])
    across = (lo < 0) & (hi > 0) | (lo < size) & (hi > size)  # across an edge: moved just inside
    assert across.any()
    assert np.allclose(shift[across], np.where(lo < 0, -lo, size - hi)[across])
    assert np.all(shift[~out & ~across] == 0)


def test_cover_texels_shrink_a_chart_larger_than_the_texture():
    corners, normal = _plane(2)
    tex, fitted = cover_texels(corners, normal, np.zeros(len(corners), np.int64), 0.02, 64, 96)  # 100 texels
    assert fitted.tolist() == [0]
    flat = tex.reshape(-1, 2)
    assert np.allclose(np.ptp(flat, axis=0), [64, 64])  # shrunk uniformly to the texture's height
    assert flat.min() >= 0 and flat[:, 0].max() <= 96 and flat[:, 1].max() <= 64
    # still an affine image of the plane: the same projection up to a scale and a shift
    ref = box_texels(corners, normal, np.array([-1.0, -1.0, 0.0]), 64 / 2.0)
    assert np.allclose(tex - tex.reshape(-1, 2).min(axis=0), ref)


@pytest.mark.parametrize("name", ["cube", "sphere", "torus"])
def test_cover_texels_of_compact_meshes_fit_unchanged(name):
    mesh = primitive(name)
    corners = mesh.vertices[mesh.faces]
    normal = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    area = 0.5 * np.linalg.norm(normal, axis=1).sum()
    scale = np.sqrt(area / (256 * 256))
    tex, fitted = cover_texels(corners, normal, np.arange(len(corners)), scale, 256, 256)
    flat = corners.reshape(-1, 3)
    centre = 0.5 * (flat.min(axis=0) + flat.max(axis=0))
    assert fitted.size == 0
    assert np.allclose(tex, box_texels(corners, normal, centre, 1 / scale) + 128)


def test_box_texels_equal_numpy_reference():
    """The kernel equals the plain numpy projection, bit for bit, ties of normal components included."""
    rng = np.random.default_rng(3)
    corners = rng.normal(size=(500, 3, 3))
    normal = rng.normal(size=(500, 3))
    normal[:60] = rng.choice([-1.0, 0.0, 1.0], size=(60, 3))  # equal components: the first is the main axis
    lo, scale = np.array([-0.5, 0.25, 1.0]), 3.7
    main = np.argmax(np.abs(normal), axis=1)
    positive = normal[np.arange(len(normal)), main] >= 0
    table = np.array([[[2, 1], [1, 2]], [[0, 2], [2, 0]], [[1, 0], [0, 1]]])  # [axis][positive]
    axes = table[main, positive.astype(int)]
    ref = np.take_along_axis((corners - lo) * scale, np.broadcast_to(axes[:, None, :], (500, 3, 2)), axis=2)
    assert np.array_equal(box_texels(corners, normal, lo, scale), ref)
    assert np.array_equal(box_texels(corners, normal, lo, scale, np.array([2.5, -1.0])), ref + [2.5, -1.0])
