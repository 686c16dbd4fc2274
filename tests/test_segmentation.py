import numpy as np
import pytest
from scipy import ndimage as ndi

import reference
from texfuse import TexfuseError, segment
from texfuse.segmentation import arrow_dams, close_dams, fill_regions, mean_filter, reduce_levels


def test_mean_filter_matches_reference_and_scipy():
    rng = np.random.default_rng(0)
    img = rng.random((13, 11)) * 255
    out = mean_filter(img, 1)
    assert np.array_equal(out, reference.mean3x3(img))
    np.testing.assert_allclose(mean_filter(img, 3), ndi.uniform_filter(
        ndi.uniform_filter(ndi.uniform_filter(img, 3, mode="nearest"), 3, mode="nearest"), 3, mode="nearest"),
        rtol=0, atol=1e-10)
    assert np.array_equal(mean_filter(img, 0), img)


def test_smooth_and_reduce_equals_the_full_size_passes():
    from texfuse.segmentation import smooth_and_reduce

    rng = np.random.default_rng(6)
    for shape in [(1, 1), (2, 5), (33, 7), (70, 41), (100, 3)]:  # one block, several, ragged last block
        img = rng.random(shape) * 255
        for passes in (0, 1, 2, 3, 5):
            for levels in (20, 7):
                assert np.array_equal(smooth_and_reduce(img, passes, levels),
                                      reduce_levels(mean_filter(img, passes), levels))


def test_mean_filter_hand_worked_corner():
    img = np.array([[9.0, 0.0], [0.0, 0.0]])
    # corner (0, 0) with replicated borders sees 9 four times
    assert mean_filter(img, 1)[0, 0] == 4.0
    assert mean_filter(img, 1)[1, 1] == 1.0


def test_reduce_levels_eq2():
    p = np.array([[0.0, 12.75, 12.749, 255.0, 127.5]])
    assert reduce_levels(p, 20).tolist() == [[0, 1, 0, 20, 10]]


def test_dams_of_a_step_reach_the_border():
    q = np.zeros((5, 6), np.uint8)
    q[:, 3:] = 5
    d = arrow_dams(q)
    # the high side of the step has 3 lower neighbours (5 at the corners through replication)
    assert d[:, 3].all() and not d[:, :3].any() and not d[:, 4:].any()
    assert np.array_equal(d, reference.dams(q))


def test_dams_match_reference_on_random_levels():
    rng = np.random.default_rng(1)
    for shape in [(1, 1), (1, 5), (4, 1), (7, 9), (40, 67)]:
        q = rng.integers(0, 4, shape).astype(np.uint8)
        for t in range(0, 9):  # every threshold the count can reach (the count is uint8 in the kernel)
            assert np.array_equal(arrow_dams(q, t), reference.dams(q, t))
    q = rng.integers(0, 256, (33, 70)).astype(np.uint8)  # the whole uint8 range
    for t in (0, 2, 7):
        assert np.array_equal(arrow_dams(q, t), reference.dams(q, t))


def test_close_dams_is_binary_dilation():
    rng = np.random.default_rng(2)
    d = rng.random((20, 17)) < 0.05
    for w in (1, 2, 3):
        ref = ndi.binary_dilation(d, structure=np.ones((3, 3), bool), iterations=w)
        assert np.array_equal(close_dams(d, w), ref)
    assert np.array_equal(close_dams(d, 0), d)


def test_fill_matches_scipy_edt_ties():
    rng = np.random.default_rng(3)
    for _ in range(200):
        H, W = rng.integers(1, 25, 2)
        raw = rng.integers(0, 6, (H, W)).astype(np.int32)  # 0 are dams; many equidistant ties
        min_region = int(rng.integers(0, 12))
        labels, count = fill_regions(raw, 5, min_region)
        ref = reference.fill(raw, 5, min_region)
        assert np.array_equal(labels, ref)
        assert count == ref.max() + 1


def test_fill_hand_worked():
    raw = np.array([[1, 0, 0, 2],
                    [1, 0, 3, 2]], np.int32)  # region 3 (one pixel) is dropped at min_region=2
    labels, count = fill_regions(raw, 3, 2)
    # (0,1), (1,1): region 1 is 1 away, region 2 two; (0,2), (1,2): region 2 is 1 away
    assert labels.tolist() == [[0, 0, 1, 1], [0, 0, 1, 1]] and count == 2


@pytest.mark.parametrize("crop", [(slice(0, 96), slice(0, 128)), (slice(200, 300), slice(150, 230))])
def test_segment_matches_reference_pipeline(crop):
    from skimage import data

    gray = data.camera()[crop].astype(float)
    for min_region in (None, 0, 30):
        seg = segment(gray, min_region=min_region)
        ref_labels, ref_dams = reference.segment(gray, min_region=min_region)
        assert np.array_equal(seg.labels, ref_labels)
        assert np.array_equal(seg.dams, ref_dams)
        assert seg.count == ref_labels.max() + 1
        assert seg.labels.dtype == np.int32


def test_segment_reference_on_other_parameters():
    from skimage import data

    gray = data.coins()[:80, :90].astype(float)
    seg = segment(gray, smooth_passes=1, levels=12, arrow_threshold=3, dam_width=2, min_region=5)
    ref, _ = reference.segment(gray, smooth_passes=1, levels=12, arrow_threshold=3, dam_width=2, min_region=5)
    assert np.array_equal(seg.labels, ref)


def test_two_halves_give_two_regions():
    img = np.zeros((20, 20))
    img[:, 10:] = 255
    seg = segment(img, min_region=0)
    assert seg.count == 2
    assert (seg.labels[:, :8] == 0).all() and (seg.labels[:, 12:] == 1).all()


def test_labels_in_raster_order_of_first_pixel():
    from skimage import data

    seg = segment(data.camera().astype(float))
    _, first = np.unique(seg.labels.ravel(), return_index=True)
    assert np.all(np.diff(first) > 0)  # label r's first pixel comes before label r+1's
    assert 100 < seg.count < 1000  # "a few hundred" on a 512 x 512 photograph


def test_constant_and_tiny_images_are_one_region():
    for shape in [(1, 1), (1, 9), (7, 7)]:
        seg = segment(np.full(shape, 42.0))
        assert seg.count == 1 and not seg.dams.any() and (seg.labels == 0).all()


def test_all_dams_is_one_region():
    # a checkerboard of levels 0/20 makes every high pixel a dam; closing covers everything
    img = (np.indices((8, 8)).sum(0) % 2) * 255.0
    seg = segment(img, smooth_passes=0, min_region=0)
    assert seg.count == 1 and (seg.labels == 0).all()


def test_nothing_survives_min_region_keeps_the_largest():
    img = np.zeros((20, 20))
    img[:, 12:] = 255
    seg = segment(img, min_region=10_000)
    assert seg.count == 1


def test_marker_method_labels_every_pixel():
    from skimage import data

    gray = data.camera()[:128, :128].astype(float)
    seg = segment(gray, method="marker")
    assert seg.labels.shape == gray.shape and seg.labels.min() == 0
    assert seg.count == seg.labels.max() + 1 and seg.count > 1
    assert seg.dams.dtype == bool


def test_input_not_modified_and_errors():
    gray = np.random.default_rng(5).random((10, 10)) * 255
    before = gray.copy()
    segment(gray)
    assert np.array_equal(gray, before)
    with pytest.raises(TexfuseError, match="`method`"):
        segment(gray, method="flood")
    with pytest.raises(TexfuseError, match="`levels`"):
        segment(gray, levels=0)
    with pytest.raises(TexfuseError, match="`min_region`"):
        segment(gray, min_region=-1)
    with pytest.raises(TexfuseError, match="`gray`"):
        segment(np.zeros((0, 3)))
    with pytest.raises(TexfuseError, match="finite"):
        segment(np.full((3, 3), np.nan))


# --- the streaming kernels, the run labeller and the in-place fill (issue 14)

@pytest.mark.parametrize("shape", [(1, 1), (1, 50), (37, 1), (2, 2), (150, 7), (70, 41)])
def test_mean_filter_equals_repeated_reference_across_row_chunks(shape):
    img = np.random.default_rng(7).random(shape) * 255
    ref = img.copy()
    for passes in range(6):
        assert np.array_equal(mean_filter(img, passes), ref), passes
        ref = reference.mean3x3(ref)


def test_closed_dams_equal_dilated_arrow_dams():
    from texfuse.segmentation import closed_dams

    rng = np.random.default_rng(8)
    for shape in [(1, 1), (1, 9), (9, 1), (2, 2), (100, 23), (41, 64)]:  # several row chunks at 100 rows
        q = rng.integers(0, 5, shape).astype(np.uint8)
        for t in (0, 2, 4):
            raw = reference.dams(q, t)
            for w in (0, 1, 2, 3):
                ref = ndi.binary_dilation(raw, structure=np.ones((3, 3), bool), iterations=w) if w else raw
                assert np.array_equal(closed_dams(q, t, w), ref), (shape, t, w)


@pytest.mark.parametrize("bands", [1, 2, 3, 7, 64])
def test_run_labeller_equals_scipy_label(bands):
    from texfuse.segmentation import _find_runs, label

    rng = np.random.default_rng(bands)
    for shape in [(1, 1), (1, 17), (17, 1), (5, 5), (64, 33), (120, 90)]:
        for density in (0.0, 0.2, 0.45, 0.7, 1.0):
            dams = rng.random(shape) < density
            ref, n_ref = ndi.label(~dams)  # 4-connected
            runs = _find_runs(dams, bands)
            got = runs.write(dams.shape, np.arange(runs.n + 1))
            assert runs.n == n_ref and np.array_equal(got, ref), (shape, density)
            assert np.array_equal(runs.sizes[1:], np.bincount(ref.ravel(), minlength=n_ref + 1)[1:])
            if n_ref:
                _, first = np.unique(ref.ravel(), return_index=True)
                assert np.array_equal(runs.first_pixel[1:], first[1:] if ref.min() == 0 else first)
    labels, n = label(np.zeros((3, 4), bool))
    assert n == 1 and (labels == 1).all()


def test_run_labeller_on_spirals_and_combs():
    # shapes whose regions join only far below where they start (many merges across bands)
    from texfuse.segmentation import _find_runs

    comb = np.ones((60, 61), bool)
    comb[:, ::2] = False  # teeth
    comb[-1] = False  # joined at the bottom row only
    spiral = np.ones((41, 41), bool)
    y, x = np.indices(spiral.shape) - 20
    spiral[(np.maximum(abs(y), abs(x)) % 4 == 0)] = False
    spiral[20, 20:] = False
    for dams in (comb, ~comb, spiral, ~spiral):
        ref, n = ndi.label(~dams)
        for bands in (1, 2, 5, 13):
            runs = _find_runs(dams, bands)
            assert runs.n == n and np.array_equal(runs.write(dams.shape, np.arange(n + 1)), ref)


def test_segment_of_picked_gray_equals_segment_of_the_array():
    from skimage import data
    from texfuse.pixel_fusion import prepare

    imgs = [data.astronaut()[:100, :130], data.coffee()[:100, :130], data.camera()[:100, :130]]
    stack = prepare(imgs)
    src = np.random.default_rng(9).integers(0, 3, (100, 130)).astype(np.int32)
    picked = stack.picked(src)
    a, b = segment(picked), segment(picked.array())
    assert np.array_equal(a.labels, b.labels) and np.array_equal(a.dams, b.dams) and a.count == b.count
    assert np.array_equal(a.reduced, b.reduced)


def test_fill_of_a_tall_image_uses_wide_row_indices():
    # 40,000 rows: row indices and squared distances beyond int16
    rng = np.random.default_rng(10)
    raw = rng.integers(0, 4, (40000, 2)).astype(np.int32)
    raw[raw == 3] = 0
    labels, count = fill_regions(raw, 2, 0)
    ref = reference.fill(raw, 2, 0)
    assert np.array_equal(labels, ref) and count == ref.max() + 1


def test_fill_without_region_pixels_is_one_region():
    labels, count = fill_regions(np.zeros((3, 5), np.int32), 4, 0)
    assert count == 1 and (labels == 0).all()


def test_non_finite_gray_is_refused_wherever_it_is():
    for passes in (0, 2):
        for value in (np.nan, np.inf, -np.inf):
            g = np.zeros((70, 9))
            g[55, 8] = value  # in a later row chunk
            with pytest.raises(TexfuseError, match="finite"):
                segment(g, smooth_passes=passes)
    with pytest.raises(TexfuseError, match="finite"):
        segment(np.full((4, 4), np.nan), method="marker")
