"""Alignment (issue 11): ``register`` recovers known warps of real photographs, ``warp`` resamples like scipy.

The warped test inputs are made with ``scipy.ndimage.map_coordinates`` (cubic
spline), never with the function under test: input B is what a camera moved
by T sees, B(T x) = I(x), so T is the transform ``register`` must return.
"""

import numpy as np
import pytest
from scipy import ndimage
from skimage import data

from texfuse import TexfuseError
from texfuse.align import MODELS, Registration, plausibility, register, warp
from texfuse.images import to_gray


def photo(name):
    im = getattr(data, name)()
    return to_gray(im) if im.ndim == 3 else im.astype(np.float64)


def similarity(tx, ty, degrees, scale, w, h):
    """Rotation and scale about the image centre, then the shift (tx, ty)."""
    c = np.array([(w - 1) / 2.0, (h - 1) / 2.0])
    a = np.radians(degrees)
    r = scale * np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    t = np.eye(3)
    t[:2, :2] = r
    t[:2, 2] = c - r @ c + (tx, ty)
    return t


def moved(image, t, order=3):
    """out(t x) = image(x): sample ``image`` at t^-1 y for every pixel y (map_coordinates, reflected border)."""
    h, w = image.shape
    ys, xs = np.mgrid[0:h, 0:w].astype(float)
    p = np.linalg.inv(t) @ np.stack([xs.ravel(), ys.ravel(), np.ones(h * w)])
    return ndimage.map_coordinates(image, [p[1] / p[2], p[0] / p[2]], order=order, mode="reflect").reshape(h, w)


def corner_error(found, true, w, h):
    """RMS over the four image corners of the distance between where the two transforms send them (px)."""
    c = np.array([[0, 0, 1], [w - 1, 0, 1], [0, h - 1, 1], [w - 1, h - 1, 1]], float).T
    a, b = found @ c, true @ c
    d = a[:2] / a[2] - b[:2] / b[2]
    return float(np.sqrt(np.mean(np.sum(d * d, axis=0))))


def recovered(image, t, model):
    h, w = image.shape
    reg = register(np.stack([image, moved(image, t)]), model)
    return reg, corner_error(reg.transforms[1], t, w, h)


# --- register: known warps -----------------------------------------------------------------------------


@pytest.mark.parametrize("name,shift", [("astronaut", (0.37, -0.81)), ("camera", (2.5, 1.25)),
                                        ("brick", (-3.7, 0.2)), ("coins", (6.3, -4.45))])
def test_fractional_shifts_are_recovered(name, shift):
    image = photo(name)
    h, w = image.shape
    t = similarity(*shift, 0.0, 1.0, w, h)
    reg, err = recovered(image, t, "translation")
    assert err < 0.02, err
    assert np.allclose(reg.transforms[1][:2, :2], np.eye(2)) and np.array_equal(reg.transforms[1][2], [0, 0, 1])
    assert np.array_equal(reg.transforms[0], np.eye(3))
    assert reg.converged.all() and reg.correlation[1] > 0.99


@pytest.mark.parametrize("name,degrees,scale", [("astronaut", 2.0, 1.0), ("camera", -2.0, 0.97),
                                                ("brick", 1.2, 1.03), ("coins", -0.6, 0.985)])
@pytest.mark.parametrize("model", ["similarity", "affine", "homography"])
def test_rotations_and_scales_are_recovered(name, degrees, scale, model):
    image = photo(name)
    h, w = image.shape
    t = similarity(1.75, -2.3, degrees, scale, w, h)
    reg, err = recovered(image, t, model)
    assert err < 0.03, err
    if model != "homography":
        assert np.array_equal(reg.transforms[1][2], [0, 0, 1])


def test_affine_shear_is_recovered():
    image = photo("astronaut")
    h, w = image.shape
    t = similarity(-1.2, 3.4, 0.5, 1.0, w, h) @ np.array([[1.0, 0.02, -5.0], [-0.015, 1.01, 3.0], [0, 0, 1]])
    reg, err = recovered(image, t, "affine")
    assert err < 0.03, err
    _, err_sim = recovered(image, t, "similarity")
    assert err_sim > 1.0  # a similarity cannot follow the shear: the test can tell the models apart


def test_mild_homography_is_recovered():
    image = photo("camera")
    h, w = image.shape
    t = similarity(2.2, -1.4, 0.8, 1.01, w, h)
    t[2, :2] = (3e-5, -2e-5)  # the third coordinate goes from 1 to 1 +- 0.015 across the image
    reg, err = recovered(image, t, "homography")
    assert err < 0.05, err
    assert reg.transforms[1][2, 2] == 1.0


def test_shift_of_five_percent_is_found():
    image = photo("astronaut")
    h, w = image.shape
    t = similarity(0.05 * w, -0.05 * h, 0.7, 1.01, w, h)
    _, err = recovered(image, t, "similarity")
    assert err < 0.03, err


@pytest.mark.parametrize("sigma", [2.0, 3.0])
@pytest.mark.parametrize("name", ["astronaut", "camera"])
def test_multi_focus_pair_is_registered(name, sigma):
    # B sharp where A is blurred (left half) and blurred where A is sharp; B then moved by a similarity
    image = photo(name)
    h, w = image.shape
    blurred = ndimage.gaussian_filter(image, sigma)
    left = np.zeros((h, w), bool)
    left[:, : w // 2] = True
    a = np.where(left, blurred, image)
    b = np.where(left, image, blurred)
    t = similarity(-4.6, 3.3, -0.8, 1.015, w, h)
    reg = register(np.stack([a, moved(b, t)]), "similarity")
    # the sharp / blurred mismatch biases the optimum slightly, more with more blur (0.05 px at sigma 2 and
    # 0.11 px at sigma 3 on camera; 0.04 px on average over bench/align.py's 50 cases)
    assert corner_error(reg.transforms[1], t, w, h) < 0.06 * sigma
    assert reg.converged[1]


def test_differently_lit_and_noisy_inputs_are_registered():
    # the fitted gain and offset absorb an exposure change; a gamma change and sensor noise cost little
    image = photo("astronaut")
    h, w = image.shape
    t = similarity(3.1, 2.4, -1.1, 0.99, w, h)
    rng = np.random.default_rng(2)
    b = moved(image, t)
    for other in (0.6 * b + 40, 255 * (np.clip(b, 0, 255) / 255) ** 1.5, b + rng.normal(0, 8, b.shape)):
        reg = register(np.stack([image, other]), "similarity")
        assert corner_error(reg.transforms[1], t, w, h) < 0.05


def test_reference_other_than_zero_gives_the_inverse():
    image = photo("coins")
    h, w = image.shape
    t = similarity(3.25, -1.5, 1.0, 1.0, w, h)
    gray = np.stack([image, moved(image, t)])
    forward = register(gray, "similarity").transforms[1]
    backward = register(gray, "similarity", reference=1)
    assert np.array_equal(backward.transforms[1], np.eye(3))
    assert corner_error(backward.transforms[0], np.linalg.inv(forward), w, h) < 0.02


def test_three_inputs_and_identical_inputs():
    image = photo("brick")
    h, w = image.shape
    t = similarity(-2.5, 0.75, 0.3, 1.0, w, h)
    reg = register(np.stack([image, image, moved(image, t)]), "affine")
    assert isinstance(reg, Registration) and reg.transforms.shape == (3, 3, 3) and reg.transforms.dtype == np.float64
    assert corner_error(reg.transforms[1], np.eye(3), w, h) < 1e-6  # identical: the identity
    assert reg.residuals[1] < 1e-6 and reg.correlation[1] > 1 - 1e-9
    assert corner_error(reg.transforms[2], t, w, h) < 0.02
    assert reg.residuals[0] == 0 and reg.iterations[0] == 0 and reg.iterations[2] > 0
    assert reg.residuals.shape == (3,) and reg.residuals.dtype == np.float64


def test_register_does_not_modify_its_input_and_is_repeatable():
    image = photo("camera")
    h, w = image.shape
    gray = np.stack([image, moved(image, similarity(1.5, 2.5, 0.2, 1.0, w, h))])
    before = gray.copy()
    first = register(gray, "homography")
    assert np.array_equal(gray, before)
    assert np.array_equal(register(gray, "homography").transforms, first.transforms)


def test_progress_gets_one_step_per_input():
    steps = []

    class Task:
        def advance(self, n=1):
            steps.append(n)

    class Progress:
        def stage(self, name, total=None):
            import contextlib

            steps.append((name, total))
            return contextlib.nullcontext(Task())

    image = photo("coins")
    register(np.stack([image, image, image]), "translation", progress=Progress())
    assert steps == [("align", 2), 1, 1]


def test_opencv_ecc_uses_the_same_convention():
    # findTransformECC(template=reference, input=k) returns the matrix that maps template pixels to the input:
    # the same as transforms[k] (integer pixel centres in both), so no conversion is needed
    cv2 = pytest.importorskip("cv2")
    image = photo("astronaut")
    h, w = image.shape
    t = similarity(2.6, -1.7, 0.9, 1.0, w, h)
    gray = np.stack([image, moved(image, t)])
    m = np.eye(2, 3, dtype=np.float32)
    _, m = cv2.findTransformECC(gray[0].astype(np.float32), gray[1].astype(np.float32), m, cv2.MOTION_AFFINE,
                                (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-7), None, 1)
    ours = register(gray, "affine").transforms[1]
    theirs = np.vstack([m, [0, 0, 1]])
    assert corner_error(theirs, t, w, h) < 0.05
    assert corner_error(ours, theirs, w, h) < 0.05


# --- register: refusals --------------------------------------------------------------------------------


@pytest.mark.parametrize("bad", ["rigid", "Similarity", None, 3])
def test_bad_model_names_align_and_the_models(bad):
    image = photo("coins")
    with pytest.raises(TexfuseError, match=r"^`align` must be one of translation, similarity, affine, "
                                           r"homography, got "):
        register(np.stack([image, image]), bad)
    assert MODELS == ("translation", "similarity", "affine", "homography")


def test_unrelated_images_are_an_error_naming_the_input():
    a, b = photo("camera"), photo("astronaut")
    for model in MODELS:
        with pytest.raises(TexfuseError, match=r"^`align`: input 2 could not be registered to input 0 \(.+\)$"):
            register(np.stack([a, a, b]), model)


def test_implausible_transform_is_an_error():
    image = photo("astronaut")
    h, w = image.shape
    t = similarity(0.0, 0.0, 0.0, 1.35, w, h)  # a zoom beyond 1.25: found, and refused
    with pytest.raises(TexfuseError, match=r"^`align`: input 1 could not be registered to input 0 \(scale "):
        register(np.stack([image, moved(image, t)]), "similarity")


@pytest.mark.parametrize("transform,reason", [
    (similarity(0, 0, 12.0, 1.0, 100, 80), "rotation 12 degrees"),
    (similarity(0, 0, 0.0, 0.75, 100, 80), "scale 0.75..0.75"),
    (similarity(21.0, 0, 0.0, 1.0, 100, 80), "shift (21, 0) px"),
    (similarity(0, -16.5, 0.0, 1.0, 100, 80), "shift (0, -16.5) px"),
    (np.array([[1, 0, 0], [0, 1, 0], [1e-2, 0, 1.0]]), "perspective too strong"),
    (np.diag([1.0, -1.0, 1.0]), "mirrors"),
])
def test_plausibility_names_the_reason(transform, reason):
    assert reason in plausibility(transform, 100, 80)


def test_plausible_transforms_pass():
    assert plausibility(np.eye(3), 100, 80) is None
    assert plausibility(similarity(19.0, -15.0, -9.5, 1.2, 100, 80), 100, 80) is None
    mild = np.eye(3)
    mild[2, :2] = (1e-3, -1e-3)
    assert plausibility(mild, 100, 80) is None


def test_small_and_constant_images_are_errors():
    rng = np.random.default_rng(0)
    small = rng.uniform(0, 255, (2, 15, 40))
    with pytest.raises(TexfuseError, match=r"^`align`: the images are 40x15; registration needs at least 16 pixels"):
        register(small, "translation")
    flat = np.stack([photo("coins"), np.full((303, 384), 7.0)])
    with pytest.raises(TexfuseError, match=r"^`align`: input 1 is a constant image"):
        register(flat, "similarity")
    with pytest.raises(TexfuseError, match=r"^`align`: input 0 is a constant image"):
        register(flat[::-1], "similarity")
    assert np.array_equal(register(small[:1], "affine").transforms, np.eye(3)[None])  # one input: nothing to do


def test_bad_stacks_and_reference():
    with pytest.raises(TexfuseError, match=r"^`gray` must be a \(K, H, W\) stack"):
        register(np.zeros((20, 20)), "translation")
    bad = np.zeros((2, 20, 20))
    bad[1, 3, 4] = np.nan
    with pytest.raises(TexfuseError, match=r"^`gray` has NaN"):
        register(bad, "translation")
    with pytest.raises(TexfuseError, match=r"^`reference` must be an input index in 0..1, got 2"):
        register(np.zeros((2, 20, 20)), "translation", reference=2)


# --- warp -------------------------------------------------------------------------------------------------


def stacks(k, h, w, seed=0):
    rng = np.random.default_rng(seed)
    colour = rng.integers(0, 256, (k, h, w, 3), dtype=np.uint8)
    gray = np.stack([to_gray(c) for c in colour])
    return gray, colour


def reference_warp(image, t):
    """Slow reference: map_coordinates(order=1) at t (x, y, 1) for every pixel, and the inside mask."""
    h, w = image.shape[:2]
    ys, xs = np.mgrid[0:h, 0:w].astype(float)
    p = t @ np.stack([xs.ravel(), ys.ravel(), np.ones(h * w)])
    with np.errstate(divide="ignore", invalid="ignore"):
        px, py = p[0] / p[2], p[1] / p[2]
    inside = (p[2] > 0) & (px >= 0) & (px <= w - 1) & (py >= 0) & (py <= h - 1)
    chans = image[..., None] if image.ndim == 2 else image
    px, py = np.where(inside, px, 0), np.where(inside, py, 0)
    out = np.stack([ndimage.map_coordinates(chans[..., c].astype(float), [py, px], order=1, mode="nearest")
                    for c in range(chans.shape[2])], axis=1)
    return out.reshape(h, w, -1), inside.reshape(h, w)


def test_warp_matches_map_coordinates_on_random_transforms():
    rng = np.random.default_rng(5)
    h, w = 37, 53
    gray, colour = stacks(4, h, w)
    transforms = np.tile(np.eye(3), (4, 1, 1))
    transforms[1] = similarity(*rng.uniform(-3, 3, 2), 7.0, 1.1, w, h)
    transforms[2, :2] = np.eye(2, 3) + rng.uniform(-0.05, 0.05, (2, 3)) + [[0, 0, 1.3], [0, 0, -2.1]]
    transforms[3] = similarity(0.4, -0.6, -3.0, 0.95, w, h)
    transforms[3, 2, :2] = rng.uniform(-4e-3, 4e-3, 2)
    gw, cw, valid = warp(gray, colour, transforms)
    for k in range(1, 4):
        ref_g, inside = reference_warp(gray[k], transforms[k])
        ref_c, _ = reference_warp(colour[k], transforms[k])
        assert np.array_equal(valid[k], inside)
        assert 0.2 < inside.mean() < 1.0  # both kinds of pixel are tested
        assert np.allclose(gw[k][inside], ref_g[..., 0][inside], rtol=0, atol=1e-9)
        assert np.array_equal(cw[k][inside], np.rint(ref_c[inside]).astype(np.uint8))
        assert np.array_equal(gw[k][~inside], gray[0][~inside])  # the fill: the reference's own values
        assert np.array_equal(cw[k][~inside], colour[0][~inside])


def test_valid_mask_hand_worked():
    gray, colour = stacks(5, 3, 4)  # W = 4: x in [0, 3]; H = 3: y in [0, 2]
    t = np.tile(np.eye(3), (5, 1, 1))
    t[1, 0, 2] = 0.5  # x + 0.5 <= 3: columns 0..2
    t[2, 0, 2] = -0.5  # x - 0.5 >= 0: columns 1..3
    t[3, 0, 2] = 1.0  # x + 1 <= 3: columns 0..2 (x = 2 samples x = 3 exactly, on the border: inside)
    t[4] = np.diag([2.0, 2.0, 1.0])  # (2x, 2y): x <= 1.5, y <= 1
    _, _, valid = warp(gray, colour, t)
    cols = lambda *c: np.array([[x in c for x in range(4)]] * 3)  # noqa: E731
    assert valid[0].all()
    assert np.array_equal(valid[1], cols(0, 1, 2))
    assert np.array_equal(valid[2], cols(1, 2, 3))
    assert np.array_equal(valid[3], cols(0, 1, 2))
    assert np.array_equal(valid[4], [[1, 1, 0, 0], [1, 1, 0, 0], [0, 0, 0, 0]])


def test_points_behind_the_horizon_are_invalid():
    gray, colour = stacks(2, 5, 6)  # W = 6, H = 5
    t = np.tile(np.eye(3), (2, 1, 1))
    t[1, 2] = (-0.5, 0.0, 1.0)  # w = 1 - x / 2: 0 or less from column 2 on
    _, _, valid = warp(gray, colour, t)
    # column 0: w = 1, (0, y) for every row; column 1: w = 1/2, (2, 2y): rows 0..2 (2y <= 4); columns 2..5: w <= 0
    expected = np.zeros((5, 6), bool)
    expected[:, 0] = True
    expected[:3, 1] = True
    assert np.array_equal(valid[1], expected)
    assert np.array_equal(valid[1], reference_warp(gray[1], t[1])[1])


def test_identity_is_a_bit_identical_copy():
    gray, colour = stacks(3, 31, 17, seed=3)
    gray += np.random.default_rng(1).uniform(0, 1e-3, gray.shape)  # values that a resampling would disturb
    gw, cw, valid = warp(gray, colour, np.tile(np.eye(3), (3, 1, 1)))
    assert np.array_equal(gw, gray) and np.array_equal(cw, colour) and valid.all()
    assert gw.dtype == np.float64 and cw.dtype == np.uint8 and valid.dtype == bool
    assert not np.shares_memory(gw, gray)


def test_integer_shift_through_the_kernel_is_exact():
    gray, colour = stacks(2, 9, 11, seed=4)
    t = np.tile(np.eye(3), (2, 1, 1))
    t[1, :2, 2] = (2.0, -1.0)  # pixel (x, y) of the reference takes input 1's pixel (x + 2, y - 1)
    gw, cw, valid = warp(gray, colour, t)
    assert np.array_equal(gw[1, 1:, :-2], gray[1, :-1, 2:])
    assert np.array_equal(cw[1, 1:, :-2], colour[1, :-1, 2:])
    assert valid[1, 1:, :-2].all() and not valid[1, 0].any() and not valid[1, :, -2:].any()


def test_warp_does_not_modify_its_inputs_and_checks_them():
    gray, colour = stacks(2, 8, 8)
    t = np.tile(np.eye(3), (2, 1, 1))
    t[1, 0, 2] = 0.3
    before = gray.copy(), colour.copy(), t.copy()
    warp(gray, colour, t)
    assert all(np.array_equal(x, y) for x, y in zip((gray, colour, t), before))
    with pytest.raises(TexfuseError, match=r"^`transforms` must be a finite \(2, 3, 3\) array, got shape \(3, 3, 3\)"):
        warp(gray, colour, np.tile(np.eye(3), (3, 1, 1)))
    with pytest.raises(TexfuseError, match=r"^`colour` must be a \(2, 8, 8, 3\) uint8 stack"):
        warp(gray, colour.astype(np.float64), t)
    t[1, 0, 0] = np.inf
    with pytest.raises(TexfuseError, match=r"^`transforms` must be a finite"):
        warp(gray, colour, t)


def test_one_pixel_wide_images_warp():
    gray, colour = stacks(2, 6, 1)
    t = np.tile(np.eye(3), (2, 1, 1))
    t[1, 1, 2] = 0.5
    gw, cw, valid = warp(gray, colour, t)
    assert np.array_equal(valid[1, :, 0], [1, 1, 1, 1, 1, 0])
    assert np.allclose(gw[1, :5, 0], (gray[1, :5, 0] + gray[1, 1:, 0]) / 2)


# --- what alignment does to a fusion (until fuse(align=...) is wired in, through register + warp) ----------


def aligned_fuse(colour, model):
    from texfuse import fuse

    gray = np.stack([to_gray(c) for c in colour])
    reg = register(gray, model)
    return fuse(list(warp(gray, colour, reg.transforms)[1])).fused, reg


def psnr(a, b, margin=16):
    d = a[margin:-margin, margin:-margin].astype(float) - b[margin:-margin, margin:-margin]
    return 10 * np.log10(255.0 ** 2 / np.mean(d * d))


def test_misaligned_multi_focus_pair_fuses_close_to_the_aligned_one():
    from texfuse import fuse

    truth = data.astronaut()
    h, w = truth.shape[:2]
    blur = np.stack([ndimage.gaussian_filter(truth[..., c].astype(float), 2.5) for c in range(3)], 2)
    top = (np.mgrid[0:h, 0:w][0] < h // 2)[..., None]
    a = np.rint(np.where(top, truth, blur)).astype(np.uint8)
    b = np.rint(np.where(top, blur, truth)).astype(np.uint8)
    t = similarity(5.5, -3.25, 0.6, 1.012, w, h)
    b_moved = np.stack([np.clip(np.rint(moved(b[..., c].astype(float), t)), 0, 255) for c in range(3)], 2)
    colour = np.stack([a, b_moved.astype(np.uint8)])
    fused, reg = aligned_fuse(colour, "similarity")
    assert corner_error(reg.transforms[1], t, w, h) < 0.1
    p_aligned = psnr(fused, truth)
    p_true = psnr(fuse(list(warp(np.stack([to_gray(c) for c in colour]), colour,
                                 np.stack([np.eye(3), t]))[1])).fused, truth)  # the true transform
    p_none = psnr(fuse(list(colour)).fused, truth)
    assert p_aligned > p_none + 8
    assert abs(p_aligned - p_true) < 0.5
    # (against the pair as if the camera had not moved, 40.8 dB here, both lose about 5 dB: B's sharp half is
    # resampled twice, by the camera model's cubic spline and by warp's bilinear interpolation)


# --- the registration kernels against references ------------------------------------------------------------

BINOMIAL = np.outer([1, 2, 1], [1, 2, 1]) / 16.0


def test_smoothed_bilinear_sampling_matches_scipy():
    from texfuse._kernels.align import smooth_bilinear

    rng = np.random.default_rng(7)
    img = rng.uniform(0, 255, (13, 17))
    smooth = ndimage.correlate(img, BINOMIAL, mode="nearest")
    pts = np.concatenate([rng.uniform(0, 1, (200, 2)) * [16, 12], [[0, 0], [16, 12], [16, 0], [0, 12], [3, 5]]])
    ours = np.array([smooth_bilinear(img, px, py) for px, py in pts])
    ref = ndimage.map_coordinates(smooth, [pts[:, 1], pts[:, 0]], order=1, mode="nearest")
    assert np.allclose(ours, ref, rtol=0, atol=1e-10)


@pytest.mark.parametrize("model", MODELS)
def test_steepest_descent_rows_match_a_numpy_reference(model):
    from texfuse.align import _NPARAMS, _Frame, _params_matrix, _Template

    rng = np.random.default_rng(8)
    level = rng.uniform(0, 255, (40, 70))
    frame = _Frame(80, 141)  # a level-1 image of a 141 x 80 input
    norm = frame.normaliser(1)
    tpl = _Template(level, norm, budget=500)  # fewer samples than pixels: the jittered lattice
    sd, hessian = tpl.for_model(model)
    xs, ys = tpl.xs, tpl.ys
    assert len(xs) <= 500 * 1.3 and xs.min() >= 1 and xs.max() <= 68 and ys.min() >= 1 and ys.max() <= 38
    smooth = ndimage.correlate(level, BINOMIAL, mode="nearest")
    assert np.allclose(tpl.t, smooth[ys, xs])
    # gradient per unit of the normalised coordinate, and the warp's derivative by finite differences
    gu = (smooth[ys, xs + 1] - smooth[ys, xs - 1]) / 2 / norm[0, 0]
    gv = (smooth[ys + 1, xs] - smooth[ys - 1, xs]) / 2 / norm[0, 0]
    u, v = norm[0, 0] * xs + norm[0, 2], norm[1, 1] * ys + norm[1, 2]
    pts = np.stack([u, v, np.ones_like(u)])
    ref = np.empty((len(xs), _NPARAMS[model]))
    eps = 1e-7
    for j in range(_NPARAMS[model]):
        p = np.zeros(_NPARAMS[model])
        p[j] = eps
        q = _params_matrix(model, p) @ pts
        du, dv = (q[0] / q[2] - u) / eps, (q[1] / q[2] - v) / eps
        ref[:, j] = gu * du + gv * dv
    assert np.allclose(sd, ref, rtol=1e-5, atol=1e-5 * np.abs(ref).max())
    assert np.allclose(hessian, sd.T @ sd)


def test_normalised_frame_round_trips_and_matches_the_pyramid():
    from texfuse.align import _Frame, _pyramid

    frame = _Frame(37, 50)
    m = similarity(2.0, -1.0, 3.0, 1.02, 50, 37)
    m[2, :2] = (1e-4, -2e-4)
    for level in range(3):
        assert np.allclose(frame.to_pixels(frame.to_normalised(m, level), level), m)
    # level-1 pixel (x, y) is the mean of the full-resolution block centred on (2x + 1/2, 2y + 1/2)
    n0, n1 = frame.normaliser(0), frame.normaliser(1)
    assert np.allclose(n1 @ [3, 4, 1], n0 @ [6.5, 8.5, 1])
    img = np.random.default_rng(9).uniform(0, 255, (263, 300))
    levels = _pyramid(img)
    assert levels[0] is img and [lv.shape for lv in levels] == [(263, 300), (131, 150), (65, 75)]  # 75 <= 128
    assert np.allclose(levels[1], img[:262].reshape(131, 2, 150, 2).mean(axis=(1, 3)))
    assert np.allclose(levels[2], levels[1][:130].reshape(65, 2, 75, 2).mean(axis=(1, 3)))
