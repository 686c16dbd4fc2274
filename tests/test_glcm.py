import numpy as np
import pytest

import reference
from texfuse import TexfuseError, glcm_features, segment
from texfuse.glcm import offsets


def test_hand_worked_two_regions():
    g = np.array([[0, 1, 1, 3],
                  [2, 2, 0, 0]], np.uint8)
    labels = np.array([[0, 0, 1, 1],
                       [0, 0, 1, 1]])
    f = glcm_features(g, labels)
    # region 0, right neighbour: pairs (0,1), (2,2) -> P = 1/2 each
    # region 1: pairs (1,3), (0,0)
    assert f.contrast.tolist() == [0.5, 2.0]
    np.testing.assert_allclose(f.entropy, [np.log(2), np.log(2)])


def test_region_without_pairs_is_zero():
    g = np.array([[5, 9, 5]], np.uint8)
    labels = np.array([[0, 1, 0]])  # region 1 is one pixel; region 0's pixels are not adjacent
    f = glcm_features(g, labels)
    assert f.contrast.tolist() == [0.0, 0.0] and f.entropy.tolist() == [0.0, 0.0]


def test_offsets_follow_scikit_image():
    assert offsets((1,), (0.0,)) == [(0, 1)]
    assert offsets((1,), (np.pi / 2,)) == [(1, 0)]
    assert offsets((2,), (np.pi / 4,)) == [(1, 1)]
    assert offsets((1,), (3 * np.pi / 4,)) == [(1, -1)]


@pytest.mark.parametrize("name", ["camera", "coins", "brick"])
def test_equals_scikit_image_on_every_region(name):
    from skimage import data

    img = getattr(data, name)()[:160, :200]
    seg = segment(img.astype(float), min_region=20)
    f = glcm_features(img, seg.labels)
    for r in range(seg.count):
        c, e = reference.glcm_region(img, seg.labels == r)
        assert f.contrast[r] == pytest.approx(c, rel=1e-12, abs=1e-12)
        assert f.entropy[r] == pytest.approx(e, rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("levels, distances, angles", [
    (256, (1, 2), (0.0, np.pi / 4, np.pi / 2, 3 * np.pi / 4)),
    (64, (1,), (np.pi / 2,)),
    (8, (3,), (0.0, np.pi)),
])
def test_equals_scikit_image_on_random_regions(levels, distances, angles):
    from skimage import data
    from skimage.segmentation import slic

    img = data.astronaut()
    gray = np.clip(np.rint(0.299 * img[..., 0] + 0.587 * img[..., 1] + 0.114 * img[..., 2]), 0, 255).astype(np.uint8)
    gray = gray[100:220, 150:300]
    labels = slic(img[100:220, 150:300], n_segments=40, start_label=0)
    f = glcm_features(gray, labels, levels=levels, distances=distances, angles=angles)
    rng = np.random.default_rng(0)
    for r in rng.choice(labels.max() + 1, 12, replace=False):
        c, e = reference.glcm_region(gray, labels == r, levels, distances, angles)
        assert f.contrast[r] == pytest.approx(c, rel=1e-12, abs=1e-12)
        assert f.entropy[r] == pytest.approx(e, rel=1e-12, abs=1e-12)


def test_thousands_of_regions_stay_linear():
    # 10,000 regions of 4 x 4 pixels: a dense R x 256 x 256 array would be 5 GiB
    g = np.random.default_rng(1).integers(0, 256, (400, 400), dtype=np.uint8)
    labels = (np.arange(400)[:, None] // 4) * 100 + np.arange(400)[None, :] // 4
    f = glcm_features(g, labels)
    assert f.contrast.shape == (10_000,)
    c, e = reference.glcm_region(g, labels == 4321)
    assert f.contrast[4321] == pytest.approx(c) and f.entropy[4321] == pytest.approx(e)


def test_input_not_modified_and_errors():
    g = np.arange(12, dtype=np.uint8).reshape(3, 4)
    labels = np.zeros((3, 4), int)
    before = g.copy()
    glcm_features(g, labels)
    assert np.array_equal(g, before)
    with pytest.raises(TexfuseError, match=r"`labels` \(shape \(3, 3\)\) must have same shape as `gray_u8` \(shape \(3, 4\)\)"):
        glcm_features(g, np.zeros((3, 3), int))
    with pytest.raises(TexfuseError, match="uint8"):
        glcm_features(g.astype(float), labels)
    with pytest.raises(TexfuseError, match="`levels`"):
        glcm_features(g, labels, levels=1000)
    with pytest.raises(TexfuseError, match=">= 0"):
        glcm_features(g, labels - 1)


def test_quantise_gray_equals_gray_u8_then_quantise():
    from texfuse.glcm import quantise, quantise_gray
    from texfuse.images import gray_u8

    gray = np.random.default_rng(2).random((30, 40)) * 300 - 20
    gray[0, :4] = [0.5, 1.5, 254.5, 255.49]  # rint ties go to even
    stack = np.stack([gray, 255 - gray, gray / 2])
    for levels in (2, 7, 64, 256):
        q = quantise_gray(stack, levels)
        assert q.shape == (30, 40, 3)
        for k in range(3):
            assert np.array_equal(q[:, :, k], quantise(gray_u8(stack[k]), levels))


def test_large_regions_sweep_the_matrix_small_ones_list_cells():
    # regions of at least L*L/8 = 8192 pixels take the dense path, the others the touched-cell list
    from skimage import data

    img = data.camera()[:200, :300]
    labels = np.zeros(img.shape, int)
    labels[:, 150:] = 1  # two 30,000-pixel regions: dense
    labels[:20, :20] = 2  # 400 pixels: listed
    f = glcm_features(img, labels, distances=(1, 2), angles=(0.0, np.pi / 2))
    for r in range(3):
        c, e = reference.glcm_region(img, labels == r, 256, (1, 2), (0.0, np.pi / 2))
        assert f.contrast[r] == pytest.approx(c, rel=1e-12) and f.entropy[r] == pytest.approx(e, rel=1e-12)


# --- row runs, the lean level pass and the exact summation order (issue 14)

def test_region_index_runs_cover_each_region_in_raster_order():
    from texfuse.glcm import RegionIndex

    rng = np.random.default_rng(3)
    labels = rng.integers(0, 5, (37, 23))
    labels[5:9] = 2  # long runs too
    idx = RegionIndex(labels)
    for r in range(idx.count):
        runs = range(idx.starts[r], idx.starts[r + 1])
        pixels = [int(idx.run_row[t]) * 23 + j for t in runs for j in range(idx.run_lo[t], idx.run_hi[t])]
        assert pixels == np.flatnonzero(labels.ravel() == r).tolist()
        assert idx.area[r] == len(pixels)


def test_region_index_count_and_label_checks_over_many_row_bands():
    from texfuse.glcm import RegionIndex

    labels = np.zeros((200, 7), np.int32)  # rows cut into several bands for the pool
    labels[150, 3] = 9
    assert RegionIndex(labels).count == 10
    assert RegionIndex(labels.astype(np.uint8)).count == 10
    labels[170, 6] = -1
    for dtype in (np.int32, np.int64):
        with pytest.raises(TexfuseError, match=">= 0"):
            RegionIndex(labels.astype(dtype))
    for shape in ((0, 5), (5, 0)):  # no pixel: no run (and no read of row[0] in an empty row)
        idx = RegionIndex(np.zeros(shape, np.int32))
        assert idx.count == 0 and idx.starts.tolist() == [0]


def test_quantise_gray_of_a_stack_equals_quantise_gray_of_its_gray():
    from skimage import data
    from texfuse.glcm import quantise_gray
    from texfuse.pixel_fusion import prepare

    stack = prepare([data.astronaut()[:50, :70], data.camera()[:50, :70], data.coffee()[:50, :70]])
    for levels in (2, 17, 256):
        assert np.array_equal(quantise_gray(stack, levels), quantise_gray(stack.gray(), levels))


def test_contrast_is_exact_for_large_sums():
    g = np.zeros((300, 401), np.uint8)
    g[:, 1::2] = 255  # every right-neighbour pair differs by 255; (0, 255) and (255, 0) equally often
    f = glcm_features(g, np.zeros(g.shape, int))
    assert f.contrast[0] == 65025.0
    assert f.entropy[0] == pytest.approx(np.log(2), rel=1e-15)


def _entropy_in_order(gray_u8, mask, dr, dc, levels, dense):
    """The entropy summed term by term: cells in increasing order (dense) or in first-touch order."""
    g = (gray_u8.astype(np.int64) * levels) // 256
    H, W = g.shape
    counts, first_touch = {}, []
    for i, j in zip(*np.nonzero(mask)):
        ii, jj = i + dr, j + dc
        if 0 <= ii < H and 0 <= jj < W and mask[ii, jj]:
            cell = int(g[i, j]) * levels + int(g[ii, jj])
            if cell not in counts:
                first_touch.append(cell)
            counts[cell] = counts.get(cell, 0) + 1
    n = sum(counts.values())
    e = 0.0
    for cell in (sorted(counts) if dense else first_touch):
        pr = counts[cell] / n
        e -= pr * np.log(pr)
    return e


def test_entropy_sums_in_the_documented_order_bit_for_bit():
    # dense regions (>= L*L/8 pixels) sum by cell, small ones in first-touch order; counts above the
    # term cache (256) and below it both occur
    from skimage import data

    img = data.camera()[:200, :300]
    img = (img // 32 * 32).astype(np.uint8)  # few levels: large counts
    labels = np.zeros(img.shape, int)
    labels[:, 150:] = 1
    labels[:30, :30] = 2  # 900 pixels: small
    labels[100:110, 10:140] = 3  # 1300 pixels: small
    for dr, dc in [(0, 1), (1, 0), (1, -1), (2, 2)]:
        f = glcm_features(img, labels, distances=(np.hypot(dr, dc),), angles=(np.arctan2(dr, dc),))
        for r in range(4):
            expected = _entropy_in_order(img, labels == r, dr, dc, 256, dense=(labels == r).sum() >= 8192)
            assert f.entropy[r] == expected, (dr, dc, r)



def test_dense_sweep_in_cell_order_when_the_cells_are_not_a_multiple_of_its_block():
    # L * L cells swept in blocks of BLOCK cells, the last one padded with empty cells
    g = np.random.default_rng(8).integers(0, 256, (60, 70), dtype=np.uint8)
    labels = np.zeros(g.shape, int)
    labels[20:, 30:] = 1
    labels[:3, :3] = 2  # 9 pixels: under L * L / 8 cells for L = 13 only
    for levels in (3, 7, 13):
        f = glcm_features(g, labels, levels=levels)
        for r in range(3):
            mask = labels == r
            expected = _entropy_in_order(g, mask, 0, 1, levels, dense=mask.sum() >= max(levels * levels // 8, 1))
            assert f.entropy[r] == expected, (levels, r)

def test_regions_with_several_runs_per_row():
    # a U and a comb: pairs at distance 2 jump across other regions' pixels
    g = np.random.default_rng(4).integers(0, 256, (40, 50), dtype=np.uint8)
    labels = np.zeros((40, 50), int)
    labels[5:35, 5:10] = 1
    labels[5:35, 20:25] = 1
    labels[30:35, 5:25] = 1
    labels[:, 30::3] = 2
    for distances, angles in [((1,), (0.0,)), ((2,), (0.0,)), ((3,), (np.pi,)), ((1, 2), (np.pi / 4, 3 * np.pi / 4))]:
        f = glcm_features(g, labels, distances=distances, angles=angles)
        for r in range(3):
            c, e = reference.glcm_region(g, labels == r, 256, distances, angles)
            assert f.contrast[r] == pytest.approx(c, rel=1e-12, abs=1e-12)
            assert f.entropy[r] == pytest.approx(e, rel=1e-12, abs=1e-12)
