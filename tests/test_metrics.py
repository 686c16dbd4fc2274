"""Tests for texfuse.metrics (SPEC section 11): hand-worked cases, scikit-image, a slow Q^AB/F reference."""

import json
import math
import statistics

import numpy as np
import pytest
from scipy import ndimage as ndi
from skimage import data
from skimage.measure import shannon_entropy
from skimage.metrics import normalized_mutual_information, peak_signal_noise_ratio, structural_similarity

from texfuse.errors import TexfuseError
from texfuse.images import to_gray
from texfuse.metrics import (
    QABF_CEILING,
    average_gradient,
    entropy,
    fusion_metrics,
    fusion_mi,
    mutual_information,
    psnr,
    qabf,
    qmi,
    spatial_frequency,
    ssim,
    standard_deviation,
)

SQUARE = np.array([[0.0, 2.0], [4.0, 6.0]])


@pytest.fixture(scope="module")
def camera():
    return data.camera()


@pytest.fixture(scope="module")
def astronaut():
    return data.astronaut()


def _h(*p):
    """Entropy in bits of a probability vector, worked out term by term."""
    return -sum(x * math.log2(x) for x in p if x > 0)


# --------------------------------------------------------------------------- EN


def test_entropy_hand_cases():
    two = np.array([[0, 255], [255, 0]], dtype=np.uint8)
    assert entropy(two) == 1.0
    four = np.array([[0, 1], [2, 3]], dtype=np.uint8)
    assert entropy(four) == 2.0
    assert entropy(np.full((5, 4), 77, dtype=np.uint8)) == 0.0
    # counts 3 : 1 -> -(3/4 log2 3/4 + 1/4 log2 1/4) = 0.8112781244591328
    assert entropy(np.array([[9, 9], [9, 200]], dtype=np.uint8)) == pytest.approx(0.8112781244591328, abs=1e-15)


def test_entropy_binning_is_floor_of_clipped_gray():
    # 128.2 and 128.7 share bin 128; 255.5 and 300 fall in bin 255; -4 in bin 0 with 0.9
    assert entropy(np.array([[128.2, 128.7]])) == 0.0
    assert entropy(np.array([[255.5, 300.0], [-4.0, 0.9]])) == 1.0
    assert entropy(np.array([[127.9, 128.0]])) == 1.0


def test_entropy_matches_skimage_shannon_entropy(camera, astronaut):
    assert entropy(camera) == pytest.approx(shannon_entropy(camera, base=2), abs=1e-12)
    a = astronaut[:, :, 1]
    assert entropy(a) == pytest.approx(shannon_entropy(a, base=2), abs=1e-12)


def test_entropy_of_colour_is_entropy_of_bt601_gray(astronaut):
    assert entropy(astronaut) == entropy(to_gray(astronaut))
    g = np.floor(to_gray(astronaut)).astype(np.uint8)
    assert entropy(astronaut) == pytest.approx(shannon_entropy(g, base=2), abs=1e-12)


# --------------------------------------------------------------------------- SF, SD, AG


def test_constant_image_has_zero_sf_sd_ag():
    c = np.full((6, 7), 131, dtype=np.uint8)
    assert spatial_frequency(c) == 0.0
    assert standard_deviation(c) == 0.0
    assert average_gradient(c) == 0.0


def test_spatial_frequency_hand_case():
    # horizontal pairs (0,2), (4,6): RF^2 = (4 + 4) / 4 = 2; vertical (0,4), (2,6): CF^2 = (16 + 16) / 4 = 8
    assert spatial_frequency(SQUARE) == pytest.approx(math.sqrt(10.0), abs=1e-15)
    # one row: CF = 0, RF^2 = (1 + 4) / 3
    assert spatial_frequency(np.array([[0.0, 1.0, 3.0]])) == pytest.approx(math.sqrt(5.0 / 3.0), abs=1e-15)


def test_spatial_frequency_matches_loops():
    rng = np.random.default_rng(1)
    g = rng.uniform(0, 255, (7, 5))
    M, N = g.shape
    rf2 = sum((g[i, j] - g[i, j - 1]) ** 2 for i in range(M) for j in range(1, N)) / (M * N)
    cf2 = sum((g[i, j] - g[i - 1, j]) ** 2 for i in range(1, M) for j in range(N)) / (M * N)
    assert spatial_frequency(g) == pytest.approx(math.sqrt(rf2 + cf2), rel=1e-13)


def test_standard_deviation_hand_case_and_pstdev(camera):
    # mean 3, squared deviations 9, 1, 1, 9 -> variance 5 (population)
    assert standard_deviation(SQUARE) == pytest.approx(math.sqrt(5.0), abs=1e-15)
    assert standard_deviation(camera) == pytest.approx(statistics.pstdev(camera.ravel().tolist()), rel=1e-12)


def test_average_gradient_hand_case():
    # (0,0): dx 2, dy 4 -> sqrt(10); (0,1): dx 0 (last column replicated), dy 4 -> sqrt(8)
    # (1,0): dx 2, dy 0 (last row replicated) -> sqrt(2); (1,1): 0
    expected = (math.sqrt(10.0) + math.sqrt(8.0) + math.sqrt(2.0)) / 4
    assert average_gradient(SQUARE) == pytest.approx(expected, abs=1e-15)


def test_average_gradient_matches_loops():
    rng = np.random.default_rng(2)
    g = rng.uniform(0, 255, (6, 9))
    M, N = g.shape
    total = 0.0
    for i in range(M):
        for j in range(N):
            dx = g[i, min(j + 1, N - 1)] - g[i, j]
            dy = g[min(i + 1, M - 1), j] - g[i, j]
            total += math.sqrt((dx * dx + dy * dy) / 2)
    assert average_gradient(g) == pytest.approx(total / (M * N), rel=1e-13)


# --------------------------------------------------------------------------- MI, fusion MI, QMI


def test_mi_of_image_with_itself_is_its_entropy(camera):
    assert mutual_information(camera, camera) == pytest.approx(entropy(camera), abs=1e-12)
    # a bijection of the levels keeps all the information
    assert mutual_information(camera, 255 - camera) == pytest.approx(entropy(camera), abs=1e-12)


def test_mi_of_independent_halves_is_zero():
    i, j = np.mgrid[0:8, 0:6]
    rows = (255 * (i % 2)).astype(np.uint8)   # depends on the row only
    cols = (255 * (j % 2)).astype(np.uint8)   # on the column only: joint uniform over 4 cells
    assert entropy(rows) == entropy(cols) == 1.0
    assert mutual_information(rows, cols) == pytest.approx(0.0, abs=1e-15)


def test_mi_hand_case_and_symmetry():
    a = np.array([[0, 0], [0, 255]], dtype=np.uint8)
    b = np.array([[0, 0], [255, 255]], dtype=np.uint8)
    # p(0,0) = 1/2, p(0,255) = 1/4, p(255,255) = 1/4
    expected = _h(3 / 4, 1 / 4) + _h(1 / 2, 1 / 2) - _h(1 / 2, 1 / 4, 1 / 4)
    assert mutual_information(a, b) == pytest.approx(expected, abs=1e-15)
    assert mutual_information(b, a) == pytest.approx(expected, abs=1e-15)


def test_mi_identity_with_skimage_nmi(camera, astronaut):
    # skimage: NMI = (H(A) + H(B)) / H(A, B), so I = H(A) + H(B) - H(A, B) = (H(A) + H(B)) (1 - 1 / NMI)
    rng = np.random.default_rng(3)
    noisy = np.clip(camera.astype(int) + rng.integers(-20, 21, camera.shape), 0, 255).astype(np.uint8)
    other = astronaut[:512, :512, 0]
    for a, b in ((camera, noisy), (camera, other)):
        nmi = normalized_mutual_information(a, b, bins=256)
        ha, hb = shannon_entropy(a, base=2), shannon_entropy(b, base=2)
        assert mutual_information(a, b) == pytest.approx((ha + hb) * (1 - 1 / nmi), abs=1e-10)


def test_fusion_mi_is_scaled_sum(camera):
    a, b = camera, camera[::-1]
    f = ((camera.astype(int) + camera[::-1]) // 2).astype(np.uint8)
    iaf, ibf = mutual_information(a, f), mutual_information(b, f)
    assert fusion_mi([a, b], f) == pytest.approx(iaf + ibf, abs=1e-12)
    c = camera.T
    icf = mutual_information(c, f)
    assert fusion_mi([a, b, c], f) == pytest.approx(2 / 3 * (iaf + ibf + icf), abs=1e-12)
    assert fusion_mi([a, a], a) == pytest.approx(2 * entropy(a), abs=1e-12)


def test_qmi_hand_cases(camera):
    assert qmi([camera, camera], camera) == pytest.approx(2.0, abs=1e-12)
    assert qmi([camera, camera, camera], camera) == pytest.approx(2.0, abs=1e-12)
    i, j = np.mgrid[0:8, 0:6]
    rows = (255 * (i % 2)).astype(np.uint8)
    cols = (255 * (j % 2)).astype(np.uint8)
    # I(rows; F=rows) / (1 + 1) = 1/2, I(cols; rows) = 0 -> (4 / 2) (1/2 + 0) = 1
    assert qmi([rows, cols], rows) == pytest.approx(1.0, abs=1e-12)
    # both constant: 0 / 0 counts 0
    c = np.full((4, 4), 10, dtype=np.uint8)
    assert qmi([c, c], c) == 0.0


def test_qmi_matches_its_formula(camera):
    a, b = camera, np.roll(camera, 7, axis=1)
    f = np.maximum(a, b)
    expected = 2 * (mutual_information(a, f) / (entropy(a) + entropy(f))
                    + mutual_information(b, f) / (entropy(b) + entropy(f)))
    assert qmi([a, b], f) == pytest.approx(expected, abs=1e-12)


# --------------------------------------------------------------------------- Q^AB/F


def _qabf_slow(sources, fused):
    """Q^AB/F by the letter of SPEC 11, pixel by pixel: Sobel with borders replicated."""
    def sobel(g):
        H, W = g.shape
        at = lambda i, j: float(g[min(max(i, 0), H - 1), min(max(j, 0), W - 1)])  # noqa: E731
        strength = [[0.0] * W for _ in range(H)]
        angle = [[0.0] * W for _ in range(H)]
        for i in range(H):
            for j in range(W):
                sx = ((at(i - 1, j + 1) + 2 * at(i, j + 1) + at(i + 1, j + 1))
                      - (at(i - 1, j - 1) + 2 * at(i, j - 1) + at(i + 1, j - 1)))
                sy = ((at(i + 1, j - 1) + 2 * at(i + 1, j) + at(i + 1, j + 1))
                      - (at(i - 1, j - 1) + 2 * at(i - 1, j) + at(i - 1, j + 1)))
                strength[i][j] = math.sqrt(sx * sx + sy * sy)
                angle[i][j] = math.pi / 2 if sx == 0 else math.atan(sy / sx)
        return strength, angle

    gf, af = sobel(to_gray(fused) if np.ndim(fused) == 3 else np.asarray(fused, dtype=float))
    num = den = 0.0
    for s in sources:
        gs, as_ = sobel(to_gray(s) if np.ndim(s) == 3 else np.asarray(s, dtype=float))
        for i in range(len(gs)):
            for j in range(len(gs[0])):
                if gs[i][j] > gf[i][j]:
                    G = gf[i][j] / gs[i][j]
                elif gf[i][j] > 0:
                    G = gs[i][j] / gf[i][j]
                else:
                    G = 1.0  # both 0: weight g_S = 0 anyway
                A = 1 - abs(as_[i][j] - af[i][j]) / (math.pi / 2)
                q = 0.9994 / (1 + math.exp(-15 * (G - 0.5))) * 0.9879 / (1 + math.exp(-22 * (A - 0.8)))
                num += q * gs[i][j]
                den += gs[i][j]
    return num / den


def test_qabf_ceiling_when_fused_equals_every_source(camera, astronaut):
    assert QABF_CEILING == pytest.approx(0.9748, abs=1e-4)
    assert qabf([camera, camera], camera) == pytest.approx(QABF_CEILING, abs=1e-12)
    assert qabf([camera, camera], camera) == pytest.approx(0.9748, abs=1e-4)
    assert qabf([astronaut] * 3, astronaut) == pytest.approx(0.9748, abs=1e-4)


def test_qabf_hand_cases():
    ramp = np.tile(np.arange(8.0) * 10, (6, 1))
    qa1 = 0.9879 / (1 + math.exp(-22 * (1 - 0.8)))
    # F = 2 S: G = 1/2 wherever S has an edge, same angles (A = 1) -> Gamma_g / (1 + e^0) * Qa(1)
    assert qabf([ramp], 2 * ramp) == pytest.approx(0.9994 / 2 * qa1, abs=1e-12)
    assert qabf([2 * ramp], ramp) == pytest.approx(0.9994 / 2 * qa1, abs=1e-12)
    # F constant: G = 0; alpha_S = atan(0 / s_x) = 0, alpha_F = pi/2 (s_x = 0) -> A = 0
    flat = np.full_like(ramp, 50.0)
    expected = 0.9994 / (1 + math.exp(7.5)) * 0.9879 / (1 + math.exp(17.6))
    assert qabf([ramp, ramp], flat) == pytest.approx(expected, rel=1e-12)


def test_qabf_nan_when_no_source_has_an_edge():
    flat = np.full((5, 5), 3, dtype=np.uint8)
    assert math.isnan(qabf([flat, flat], np.eye(5, dtype=np.uint8) * 200))


def test_qabf_blurred_fusion_scores_lower(camera):
    g = camera.astype(float)
    blurred = ndi.gaussian_filter(g, 2.0)
    left, right = g.copy(), g.copy()
    left[:, 256:] = blurred[:, 256:]     # multi-focus pair: each source sharp on one half
    right[:, :256] = blurred[:, :256]
    sharp = qabf([left, right], g)
    soft = qabf([left, right], blurred)
    average = qabf([left, right], (left + right) / 2)
    assert sharp > average > soft
    assert sharp < QABF_CEILING


@pytest.mark.parametrize("case", ["uint8", "few_levels", "rgb_three_sources"])
def test_qabf_matches_slow_reference(case):
    rng = np.random.default_rng({"uint8": 10, "few_levels": 11, "rgb_three_sources": 12}[case])
    if case == "uint8":
        sources = [rng.integers(0, 256, (12, 10), dtype=np.uint8) for _ in range(2)]
        fused = np.maximum(*sources)
    elif case == "few_levels":  # many s_x = 0 and g_S = g_F ties
        sources = [rng.integers(0, 3, (12, 10), dtype=np.uint8) for _ in range(2)]
        fused = sources[0].copy()
        fused[:, 5:] = sources[1][:, 5:]
    else:
        sources = [rng.integers(0, 256, (12, 10, 3), dtype=np.uint8) for _ in range(3)]
        fused = rng.integers(0, 256, (12, 10, 3), dtype=np.uint8)
    assert qabf(sources, fused) == pytest.approx(_qabf_slow(sources, fused), abs=1e-12)


# --------------------------------------------------------------------------- PSNR, SSIM


def test_psnr_hand_and_skimage(astronaut):
    off = astronaut.astype(int)
    off = np.where(off < 255, off + 1, off - 1).astype(np.uint8)  # every value off by 1: MSE = 1
    assert psnr(astronaut, off) == pytest.approx(20 * math.log10(255), abs=1e-12)
    assert psnr(astronaut, astronaut) == math.inf
    rng = np.random.default_rng(4)
    noisy = np.clip(astronaut + rng.normal(0, 12, astronaut.shape), 0, 255).astype(np.uint8)
    assert psnr(astronaut, noisy) == pytest.approx(
        peak_signal_noise_ratio(astronaut, noisy, data_range=255), abs=1e-10)


def test_ssim_matches_skimage(astronaut):
    rng = np.random.default_rng(5)
    noisy = np.clip(astronaut + rng.normal(0, 12, astronaut.shape), 0, 255).astype(np.uint8)
    expected = structural_similarity(astronaut, noisy, channel_axis=-1, data_range=255)
    assert ssim(astronaut, noisy) == pytest.approx(expected, abs=1e-12)
    assert ssim(astronaut, astronaut) == pytest.approx(1.0, abs=1e-12)
    assert 0 < ssim(astronaut, noisy) < 1


def test_ssim_too_small_raises():
    a = np.zeros((5, 9, 3), dtype=np.uint8)
    with pytest.raises(TexfuseError, match="7 x 7"):
        ssim(a, a)


# --------------------------------------------------------------------------- fusion_metrics


def test_fusion_metrics_agrees_with_the_single_metrics(astronaut):
    a = astronaut
    b = np.ascontiguousarray(astronaut[:, ::-1])
    f = ((a.astype(int) + b) // 2).astype(np.uint8)
    m = fusion_metrics([a, b], f)
    assert list(m) == ["EN", "SF", "SD", "AG", "MI", "QMI", "QABF"]
    assert all(type(v) is float and math.isfinite(v) for v in m.values())
    json.dumps(m, allow_nan=False)
    fg, ag, bg = to_gray(f), to_gray(a), to_gray(b)
    assert m["EN"] == entropy(fg)
    assert m["SD"] == standard_deviation(fg)
    # the kernel sums row by row, NumPy pairwise over the image: equal up to rounding
    assert m["SF"] == pytest.approx(spatial_frequency(fg), rel=1e-13)
    assert m["AG"] == pytest.approx(average_gradient(fg), rel=1e-13)
    assert m["MI"] == pytest.approx(mutual_information(ag, fg) + mutual_information(bg, fg), abs=1e-12)
    assert m["QMI"] == pytest.approx(qmi([ag, bg], fg), abs=1e-12)
    assert m["QABF"] == pytest.approx(qabf([ag, bg], fg), abs=1e-12)

    r = fusion_metrics([a, b], f, reference=a)
    assert list(r) == ["EN", "SF", "SD", "AG", "MI", "QMI", "QABF", "PSNR", "SSIM"]
    assert r["PSNR"] == pytest.approx(peak_signal_noise_ratio(a, f, data_range=255), abs=1e-10)
    assert r["SSIM"] == pytest.approx(structural_similarity(a, f, channel_axis=-1, data_range=255), abs=1e-12)
    assert all(type(v) is float for v in r.values())


def test_fusion_metrics_gray_inputs(camera):
    m = fusion_metrics([camera, camera], camera)
    assert m["EN"] == pytest.approx(shannon_entropy(camera, base=2), abs=1e-12)
    assert m["QMI"] == pytest.approx(2.0, abs=1e-12)
    assert m["QABF"] == pytest.approx(0.9748, abs=1e-4)


def test_inputs_not_modified(astronaut):
    a = astronaut.copy()
    b = np.ascontiguousarray(astronaut[::-1])
    f = np.maximum(a, b)
    g = to_gray(a)
    keep = [x.copy() for x in (a, b, f, g)]
    fusion_metrics([a, b], f, reference=b)
    for fn in (entropy, spatial_frequency, standard_deviation, average_gradient):
        fn(g)
    mutual_information(g, f)
    qabf([g, b], f)
    qmi([a, g], f)
    psnr(a, f)
    for x, y in zip((a, b, f, g), keep):
        np.testing.assert_array_equal(x, y)


def _check_message(exc, *parts):
    msg = str(exc.value)
    assert "\n" not in msg
    for p in parts:
        assert p in msg, (p, msg)


def test_bad_shapes_raise():
    a = np.zeros((4, 5, 3), dtype=np.uint8)
    b = np.zeros((4, 6, 3), dtype=np.uint8)
    with pytest.raises(TexfuseError) as e:
        fusion_metrics([a, b], a)
    _check_message(e, "`sources[1]`", "(4, 6, 3)", "`fused`", "(4, 5, 3)")
    with pytest.raises(TexfuseError) as e:
        qabf([a], b)
    _check_message(e, "`sources[0]`", "(4, 5, 3)", "(4, 6, 3)")
    with pytest.raises(TexfuseError) as e:
        mutual_information(a[:, :, 0], b)
    _check_message(e, "`a`", "(4, 5)", "`b`", "(4, 6, 3)")
    with pytest.raises(TexfuseError) as e:
        fusion_metrics([a, a], a, reference=b)
    _check_message(e, "`reference`", "(4, 6, 3)", "(4, 5, 3)")
    with pytest.raises(TexfuseError) as e:
        psnr(a, b)
    _check_message(e, "`reference`", "`image`")
    with pytest.raises(TexfuseError, match="empty"):
        fusion_metrics([], a)
    with pytest.raises(TexfuseError, match=r"`gray` must have shape \(H, W\), \(H, W, 3\) or \(H, W, 4\), got \(4, 5, 2\)"):
        entropy(np.zeros((4, 5, 2), dtype=np.uint8))
    with pytest.raises(TexfuseError, match="`gray` has NaN or infinite values"):
        entropy(np.array([[1.0, np.nan]]))


@pytest.mark.parametrize("shape", [(13, 9), (13, 9, 3), (1, 7), (6, 1)])
def test_fusion_metrics_in_blocks_of_rows_equals_one_block(shape):
    # each block sees one row of context above and below: the sums are those of the whole image
    rng = np.random.default_rng(sum(shape))
    sources = [rng.integers(0, 256, shape, dtype=np.uint8) for _ in range(3)]
    fused = rng.integers(0, 256, shape, dtype=np.uint8)
    whole = fusion_metrics(sources, fused, block_rows=shape[0])
    for rows in (1, 2, 5):
        assert fusion_metrics(sources, fused, block_rows=rows) == pytest.approx(whole, rel=1e-12, nan_ok=True)
    g = [to_gray(s) if s.ndim == 3 else s.astype(float) for s in sources]
    f = to_gray(fused) if fused.ndim == 3 else fused.astype(float)
    assert whole["SF"] == pytest.approx(spatial_frequency(f), rel=1e-13)
    assert whole["AG"] == pytest.approx(average_gradient(f), rel=1e-13)
    if shape[0] > 1 and shape[1] > 1:
        assert whole["QABF"] == pytest.approx(_qabf_slow(g, f), abs=1e-12)
