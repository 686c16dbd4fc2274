import numpy as np
import pytest

import reference
from texfuse import TexfuseError, variance_fuse
from texfuse.pixel_fusion import scan_gray


def test_hand_worked_1x2():
    # seed max: F = [100, 200]; p0: neighbour {200}: |10-200|=190, |100-200|=100 -> input 1;
    # p1: neighbour {100 (updated)}: |200-100|=100, |100-100|=0 -> input 1
    a = np.array([[10, 200]], np.uint8)
    b = np.array([[100, 100]], np.uint8)
    fused, src = variance_fuse([a, b])
    assert src.tolist() == [[1, 1]]
    assert fused[..., 0].tolist() == [[100, 100]]


def test_hand_worked_3x3_centre_takes_the_neighbour_mean():
    a = np.full((3, 3), 50, np.uint8)
    b = np.full((3, 3), 60, np.uint8)
    a[1, 1], b[1, 1] = 10, 52  # neighbours of the centre all end at 50 -> 52 is nearer
    f, src = scan_gray(np.stack([a, b]).astype(float))
    # the first pixel sees seed 60s around it -> takes 60 (b); its neighbours then see a mix
    ref_f, ref_s = reference.scan_fuse(np.stack([a, b]).astype(float))
    assert np.array_equal(f, ref_f) and np.array_equal(src, ref_s)
    assert src[1, 1] == 1


@pytest.mark.parametrize("seed", ["max", "min"])
@pytest.mark.parametrize("K", [2, 3, 4])
def test_scan_matches_exact_reference_with_ties(seed, K):
    rng = np.random.default_rng(K)
    for H, W in [(1, 1), (1, 7), (6, 1), (5, 6), (9, 8)]:
        gray = rng.integers(0, 4, (K, H, W)).astype(float)  # few levels: many ties
        f, s = scan_gray(gray, seed)
        rf, rs = reference.scan_fuse(gray, seed)
        assert np.array_equal(s, rs), (H, W)
        assert np.array_equal(f, rf)


def test_scan_matches_reference_on_real_photo_crop():
    from skimage import data

    a = data.camera()[100:130, 200:240]
    b = data.moon()[100:130, 200:240]
    c = data.coins()[50:80, 100:140]
    gray = np.stack([a, b, c]).astype(float)
    f, s = scan_gray(gray)
    rf, rs = reference.scan_fuse(gray)
    assert np.array_equal(s, rs)


def test_one_pixel_keeps_seed():
    fused, src = variance_fuse([np.array([[3]], np.uint8), np.array([[9]], np.uint8)])
    assert src.tolist() == [[1]] and fused.tolist() == [[[9, 9, 9]]]
    fused, src = variance_fuse([np.array([[3]], np.uint8), np.array([[9]], np.uint8)], seed="min")
    assert src.tolist() == [[0]]


def test_constant_inputs_take_the_first():
    imgs = [np.full((4, 5), 7, np.uint8)] * 3
    _, src = variance_fuse(imgs)
    assert (src == 0).all()


def test_colour_comes_from_the_chosen_input():
    rng = np.random.default_rng(3)
    imgs = [rng.integers(0, 256, (8, 9, 3), dtype=np.uint8) for _ in range(3)]
    fused, src = variance_fuse(imgs)
    for k in range(3):
        assert np.array_equal(fused[src == k], imgs[k][src == k])


def test_classic_rules():
    a = np.array([[1, 9], [5, 5]], np.uint8)
    b = np.array([[4, 2], [5, 0]], np.uint8)
    assert variance_fuse([a, b], rule="max")[1].tolist() == [[1, 0], [0, 0]]
    assert variance_fuse([a, b], rule="min")[1].tolist() == [[0, 1], [0, 1]]
    mean, src = variance_fuse([a, b], rule="mean")
    assert mean[..., 0].tolist() == [[2, 6], [5, 2]] and (src == -1).all()  # rint: 2.5 -> 2


def test_inputs_not_modified():
    rng = np.random.default_rng(4)
    imgs = [rng.integers(0, 256, (6, 7, 3), dtype=np.uint8) for _ in range(2)]
    copies = [im.copy() for im in imgs]
    variance_fuse(imgs)
    assert all(np.array_equal(a, b) for a, b in zip(imgs, copies))


def test_bad_parameters():
    a = np.zeros((3, 3), np.uint8)
    with pytest.raises(TexfuseError, match="`rule`"):
        variance_fuse([a, a], rule="median")
    with pytest.raises(TexfuseError, match="`seed`"):
        variance_fuse([a, a], seed="mid")
    with pytest.raises(TexfuseError, match="differ in size"):
        variance_fuse([a, np.zeros((3, 4), np.uint8)])
    with pytest.raises(TexfuseError, match="only one"):
        variance_fuse([a])


@pytest.mark.parametrize("chunks", [2, 3, 7, 40])
def test_banded_scan_equals_the_sequential_scan(chunks):
    from skimage import data

    rng = np.random.default_rng(chunks)
    cases = [
        np.stack([data.camera()[:120, :90], data.coins()[:120, :90], data.moon()[:120, :90]]).astype(float),
        rng.integers(0, 3, (2, 45, 30)).astype(float),  # many ties
        rng.random((4, 41, 17)) * 255,
    ]
    for gray in cases:
        for seed in ("max", "min"):
            f1, s1 = scan_gray(gray, seed, chunks=1)
            fk, sk = scan_gray(gray, seed, chunks=chunks)
            assert np.array_equal(s1, sk) and np.array_equal(f1, fk)


def test_banded_scan_matches_exact_reference():
    rng = np.random.default_rng(11)
    gray = rng.integers(0, 5, (3, 12, 9)).astype(float)
    rf, rs = reference.scan_fuse(gray)
    f, s = scan_gray(gray, chunks=4)
    assert np.array_equal(s, rs) and np.array_equal(f, rf)


# --- the lean route (gray computed from the colour stack) and the validity mask (issue 14)

def _mixed_inputs(rng, H=23, W=31):
    """8-bit inputs of every kind: RGB, gray, RGBA, and a bool image (0 / 255)."""
    return [rng.integers(0, 256, (H, W, 3), dtype=np.uint8),
            rng.integers(0, 256, (H, W), dtype=np.uint8),
            rng.integers(0, 256, (H, W, 4), dtype=np.uint8),
            rng.random((H, W)) < 0.5]


def test_stack_gray_equals_to_gray_bit_for_bit():
    from texfuse.images import as_image, to_gray
    from texfuse.pixel_fusion import prepare

    imgs = _mixed_inputs(np.random.default_rng(20))
    stack = prepare(imgs)
    assert stack.values is None  # 8-bit: no gray stack stored
    gray = stack.gray()
    for k, im in enumerate(imgs):
        assert np.array_equal(gray[k], to_gray(as_image(im)))
    src = np.random.default_rng(21).integers(0, len(imgs), gray.shape[1:]).astype(np.int32)
    assert np.array_equal(stack.picked(src).array(), np.take_along_axis(gray, src[None], 0)[0])


@pytest.mark.parametrize("rule", ["scan", "max", "min", "mean"])
@pytest.mark.parametrize("seed", ["max", "min"])
def test_lean_route_equals_the_gray_stack_route(rule, seed):
    from texfuse.pixel_fusion import _prepare, fuse_inputs, fuse_stack, prepare

    rng = np.random.default_rng(22)
    imgs = _mixed_inputs(rng, 70, 45)
    inter, src, if_gray = fuse_stack(*_prepare(imgs), rule, seed)
    inter2, src2, picked = fuse_inputs(prepare(imgs), rule, seed)
    picked = picked if isinstance(picked, np.ndarray) else picked.array()
    assert np.array_equal(inter, inter2) and np.array_equal(src, src2) and np.array_equal(if_gray, picked)


@pytest.mark.parametrize("seed", ["max", "min"])
@pytest.mark.parametrize("K", [2, 3, 5])
def test_masked_scan_matches_masked_reference(seed, K):
    import reference_masked
    from texfuse.pixel_fusion import fuse_stack

    rng = np.random.default_rng(30 + K)
    for H, W in [(1, 1), (1, 6), (5, 1), (6, 7), (11, 9)]:
        gray = rng.integers(0, 4, (K, H, W)).astype(float)  # few levels: many ties
        valid = rng.random((K, H, W)) < 0.6
        colour = rng.integers(0, 256, (K, H, W, 3), dtype=np.uint8)
        inter, s, f = fuse_stack(gray, colour, "scan", seed, valid=valid)
        rf, rs = reference_masked.scan_fuse_masked(gray, valid, seed)
        assert np.array_equal(s, rs), (H, W)
        assert np.array_equal(f, rf)
        assert np.array_equal(inter, np.take_along_axis(colour, s[None, :, :, None].astype(np.intp), 0)[0])
        chosen_valid = np.take_along_axis(valid, s[None].astype(np.intp), 0)[0]
        assert (chosen_valid | (s == 0)).all()  # never an invalid input; input 0 always a candidate


def test_masked_banded_scan_equals_sequential_and_reference():
    import reference_masked
    from texfuse.pixel_fusion import Stack, _scan

    rng = np.random.default_rng(40)
    gray = rng.integers(0, 5, (3, 40, 13)).astype(float)
    valid = rng.random(gray.shape) < 0.5
    stack = Stack(np.zeros(gray.shape + (3,), np.uint8), values=gray)  # a (K, H, W, 3) stack: K views
    s1, _ = _scan(stack, "max", valid, chunks=1)
    for chunks in (2, 5, 40):
        sk, _ = _scan(stack, "max", valid, chunks=chunks)
        assert np.array_equal(s1, sk)
    assert np.array_equal(s1, reference_masked.scan_fuse_masked(gray, valid)[1])


@pytest.mark.parametrize("rule", ["scan", "max", "min", "mean"])
def test_all_true_mask_is_no_mask(rule):
    from texfuse.pixel_fusion import fuse_inputs, prepare

    from skimage import data

    imgs = [data.astronaut()[:90, :120], data.coffee()[:90, :120], data.camera()[:90, :120]]
    stack = prepare(imgs)
    plain = fuse_inputs(stack, rule)
    masked = fuse_inputs(stack, rule, valid=np.ones((3, 90, 120), bool))
    for a, b in zip(plain, masked):
        a = a if isinstance(a, np.ndarray) else a.array()
        b = b if isinstance(b, np.ndarray) else b.array()
        assert np.array_equal(a, b)


@pytest.mark.parametrize("rule", ["max", "min"])
def test_masked_classic_rules_match_reference(rule):
    import reference_masked
    from texfuse.pixel_fusion import fuse_stack

    rng = np.random.default_rng(50)
    gray = rng.integers(0, 3, (4, 9, 8)).astype(float)
    valid = rng.random(gray.shape) < 0.5
    _, s, f = fuse_stack(gray, np.zeros(gray.shape + (3,), np.uint8), rule, valid=valid)
    rs = reference_masked.pick_masked(gray, valid, rule)
    assert np.array_equal(s, rs) and np.array_equal(f, np.take_along_axis(gray, rs[None], 0)[0])


def test_masked_mean_matches_reference():
    import reference_masked
    from texfuse.pixel_fusion import fuse_stack

    rng = np.random.default_rng(51)
    colour = rng.integers(0, 256, (3, 7, 6, 3), dtype=np.uint8)
    gray = colour[..., 0].astype(float)
    valid = rng.random((3, 7, 6)) < 0.5
    mean, s, f = fuse_stack(gray, colour, "mean", valid=valid)
    assert np.array_equal(mean, reference_masked.mean_masked(colour, valid)) and (s == -1).all()
    used = valid.copy()
    used[0] = True
    np.testing.assert_allclose(f, (gray * used).sum(0) / used.sum(0), rtol=1e-15)


def test_many_inputs_pack_choices_in_several_words():
    # K = 17 and 33 need 5 and 6 bits a choice: more than one 64-bit word per pixel
    rng = np.random.default_rng(60)
    for K in (17, 33):
        gray = rng.integers(0, 6, (K, 4, 9)).astype(float)
        for seed in ("max", "min"):
            f, s = scan_gray(gray, seed)
            rf, rs = reference.scan_fuse(gray, seed)
            assert np.array_equal(s, rs) and np.array_equal(f, rf)


def test_bad_valid_mask():
    from texfuse.pixel_fusion import fuse_stack

    gray = np.zeros((2, 3, 4))
    colour = np.zeros((2, 3, 4, 3), np.uint8)
    with pytest.raises(TexfuseError, match=r"`valid` must be a \(2, 3, 4\) bool array"):
        fuse_stack(gray, colour, valid=np.ones((2, 3, 3), bool))
    with pytest.raises(TexfuseError, match="`valid`"):
        fuse_stack(gray, colour, valid=np.ones((2, 3, 4)))


def test_prepare_uses_8_bit_rgb_inputs_as_they_are():
    from texfuse.pixel_fusion import prepare

    rng = np.random.default_rng(70)
    rgb = rng.integers(0, 256, (12, 9, 3), dtype=np.uint8)
    gray = rng.integers(0, 256, (12, 9), dtype=np.uint8)
    stack = prepare([rgb, gray])
    assert np.shares_memory(stack.colours[0], rgb)  # no copy
    assert not stack.colours[0].flags.writeable and rgb.flags.writeable  # a read-only view; the input untouched
    assert np.array_equal(stack.colours[1], np.repeat(gray[:, :, None], 3, axis=2))
    assert stack.colour().shape == (2, 12, 9, 3)
    readonly = rgb.copy()
    readonly.flags.writeable = False  # as images read from files are
    inter, src = variance_fuse([readonly, rgb])
    assert np.array_equal(inter, rgb)
