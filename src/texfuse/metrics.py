"""Fusion-quality metrics (SPEC section 11).

Every metric but PSNR and SSIM works on the BT.601 gray image (float64 on the
0..255 scale, :func:`texfuse.images.to_gray`) of each source S_1..S_K and of the
fused image F. Everything is linear in the pixel count: NumPy for the
histograms and the single-image metrics, one numba kernel
(``_kernels.metrics``) for the gradient sums of ``fusion_metrics`` and for
Q^AB/F.

Conventions where SPEC 11 leaves a choice (each repeated in the function's
docstring):

- Histogram binning (EN, MI, QMI): 256 integer bins, a gray value g falls in bin
  ``floor(clip(g, 0, 255))``; so a uint8 image has one bin per level and a
  BT.601 gray of 128.7 counts in bin 128.
- SF: ``RF^2`` and ``CF^2`` are the sums of the squared differences of the
  horizontally / vertically adjacent pixel pairs, each divided by ``M N`` (not by
  the number of pairs).
- AG: the image is padded by replicating its last row and column, so the
  forward difference is 0 across the last column (dx) and the last row (dy);
  the mean is over all ``M N`` pixels.
- Q^AB/F: Sobel 3 x 3 with borders replicated (the operations of
  ``scipy.ndimage.sobel`` with ``mode="nearest"``); ``s_x`` is the derivative along the columns (to the
  right), ``s_y`` along the rows (downwards). Where ``g_S = g_F = 0``, G = 1
  (the pixel's weight ``g_S`` is 0, so this does not change Q). As SPEC and the
  paper write it, alpha = pi/2 wherever ``s_x = 0`` (whatever the sign of
  ``s_y``) and ``|alpha_S - alpha_F|`` is not wrapped: two near-vertical edges
  whose atan falls on opposite sides of +-pi/2 get A close to -1.
- Degenerate cases: a QMI term with ``H(S_k) + H(F) = 0`` (both constant) counts
  0, as when only one of them is constant; Q^AB/F is NaN when no source has any
  edge (zero total weight); PSNR is ``inf`` for identical images.
  (``report.json`` writes non-finite values as ``null``.)

References
----------
.. [1] Xydeas, C. S. and Petrovic, V. "Objective image fusion performance
   measure." Electronics Letters 36(4), 308-309, 2000.
.. [2] Hossny, M., Nahavandi, S. and Creighton, D. "Comments on 'Information
   measure for performance of image fusion'." Electronics Letters 44(18),
   1066-1067, 2008.
.. [3] Eskicioglu, A. M. and Fisher, P. S. "Image quality measures and their
   performance." IEEE Trans. Communications 43(12), 2959-2965, 1995.
"""

from __future__ import annotations

import math

import numpy as np

from .errors import TexfuseError

LEVELS = 256

# Q^AB/F constants (SPEC 11, Xydeas and Petrovic 2000)
GAMMA_G, KAPPA_G, SIGMA_G = 0.9994, -15.0, 0.5
GAMMA_A, KAPPA_A, SIGMA_A = 0.9879, -22.0, 0.8
_QABF_CONSTANTS = np.array([GAMMA_G, KAPPA_G, SIGMA_G, GAMMA_A, KAPPA_A, SIGMA_A])
#: Q^AB/F when F equals every source: G = A = 1 in both sigmoids (about 0.97479).
QABF_CEILING = (GAMMA_G / (1.0 + math.exp(KAPPA_G * (1.0 - SIGMA_G)))
                * GAMMA_A / (1.0 + math.exp(KAPPA_A * (1.0 - SIGMA_A))))


class _Accumulator:
    """The sums behind every metric of ``fusion_metrics``, added block of rows by block of rows."""

    def __init__(self, k: int):
        self.f_hist = np.zeros(LEVELS, np.int64)
        self.s_hist = np.zeros((k, LEVELS), np.int64)
        self.joint = np.zeros((k, LEVELS * LEVELS), np.int64)
        self.n = 0
        self.mean = 0.0
        self.m2 = 0.0  # sum of squared deviations from the mean (Chan et al.'s pairwise update)
        self.rf2 = self.cf2 = self.ag = 0.0
        self.q_num = self.q_den = 0.0

    def add_rows(self, sources, fused, r0: int, r1: int) -> None:
        height = np.shape(fused)[0]
        e0, e1 = max(0, r0 - 1), min(height, r1 + 1)  # one row of context each side, for the differences
        inner = slice(r0 - e0, r1 - e0)
        f = _gray(np.asarray(fused)[e0:e1], "fused")
        fi = f[inner]
        fb = _bins(fi)
        self.f_hist += np.bincount(fb, minlength=LEVELS)
        n, mean = fi.size, float(fi.mean())
        m2 = float(np.square(fi - mean).sum())
        delta = mean - self.mean
        total = self.n + n
        self.m2 += m2 + delta * delta * self.n * n / total
        self.mean += delta * n / total
        self.n = total
        s = np.empty((len(sources),) + f.shape)
        for k, src in enumerate(sources):
            s[k] = _gray(np.asarray(src)[e0:e1], f"sources[{k}]")
            sb = _bins(s[k][inner])
            self.s_hist[k] += np.bincount(sb, minlength=LEVELS)
            self.joint[k] += np.bincount(sb * LEVELS + fb, minlength=LEVELS * LEVELS)
        rf2, cf2, ag, q_num, q_den = _gradient_sums(f, s, r0 - e0, r1 - r0)
        self.rf2 += rf2
        self.cf2 += cf2
        self.ag += ag
        self.q_num += q_num
        self.q_den += q_den

    def metrics(self) -> dict:
        mis = [_mi_joint(j.reshape(LEVELS, LEVELS), self.n) for j in self.joint]
        hf = _entropy_counts(self.f_hist)
        qmi = 0.0
        for mi, hist in zip(mis, self.s_hist):
            den = _entropy_counts(hist) + hf
            qmi += mi / den if den > 0 else 0.0
        return {
            "EN": hf,
            "SF": float(math.sqrt(self.rf2 / self.n + self.cf2 / self.n)),
            "SD": float(math.sqrt(self.m2 / self.n)),
            "AG": self.ag / self.n,
            "MI": _fusion_mi(mis),
            "QMI": 4.0 / len(mis) * qmi,
            "QABF": self.q_num / self.q_den if self.q_den > 0 else float("nan"),
        }


# --------------------------------------------------------------------------- validation


def _gray(image, name: str) -> np.ndarray:
    """(H, W) float64 gray on 0..255 of a gray or colour image; floats in 2-D are taken as gray values."""
    arr = np.asarray(image)
    if arr.ndim == 2 and np.issubdtype(arr.dtype, np.floating):
        if arr.size == 0:
            raise TexfuseError(f"`{name}` is empty (shape {arr.shape})")
        if not np.all(np.isfinite(arr)):
            raise TexfuseError(f"`{name}` has NaN or infinite values")
        return arr.astype(np.float64, copy=True)
    from .images import as_image, to_gray

    return to_gray(as_image(arr, name))


def _same_size(a: np.ndarray, a_name: str, b: np.ndarray, b_name: str) -> None:
    if np.shape(a)[:2] != np.shape(b)[:2]:
        raise TexfuseError(f"`{a_name}` (shape {np.shape(a)}) must have the same height and width as "
                           f"`{b_name}` (shape {np.shape(b)})")


def _sources(sources, fused) -> list:
    """The sources as a list, each checked to have the fused image's height and width."""
    sources = list(sources)
    if not sources:
        raise TexfuseError("`sources` is empty: the metrics need at least one source image")
    for k, s in enumerate(sources):
        _same_size(s, f"sources[{k}]", fused, "fused")
    return sources


# --------------------------------------------------------------------------- histograms


def _bins(gray: np.ndarray) -> np.ndarray:
    """Bin index 0..255 of every pixel: ``floor(clip(gray, 0, 255))``, flattened, int64."""
    return np.floor(np.clip(gray, 0.0, LEVELS - 1)).astype(np.int64).ravel()


def _entropy_counts(counts: np.ndarray) -> float:
    """Shannon entropy in bits of a histogram of counts (zero bins skipped)."""
    total = counts.sum()
    p = counts[counts > 0] / total
    return float(-(p * np.log2(p)).sum())


def _mi_bins(a: np.ndarray, b: np.ndarray) -> float:
    """I(A; B) in bits from the 256 x 256 joint histogram of two bin-index vectors."""
    return _mi_joint(np.bincount(a * LEVELS + b, minlength=LEVELS * LEVELS).reshape(LEVELS, LEVELS), a.size)


def _mi_joint(joint: np.ndarray, n: int) -> float:
    """I(A; B) in bits from a 256 x 256 joint histogram of ``n`` pixel pairs."""
    pab = joint / n
    pa = pab.sum(axis=1)
    pb = pab.sum(axis=0)
    nz = pab > 0
    outer = np.outer(pa, pb)[nz]
    mi = float((pab[nz] * np.log2(pab[nz] / outer)).sum())
    return max(mi, 0.0)  # >= 0 in exact arithmetic; drop a -1e-16 of rounding


# --------------------------------------------------------------------------- single-image metrics


def entropy(gray) -> float:
    """Entropy EN of an image's 256-bin gray histogram, in bits.

    Parameters
    ----------
    gray : (H, W) float or integer ndarray, or (H, W, 3) uint8 ndarray
        Gray values on 0..255 (a colour image is turned to BT.601 gray first).

    Returns
    -------
    en : float
        ``-sum_l p_l log2 p_l`` over the non-empty bins; bin of a pixel
        ``floor(clip(g, 0, 255))`` (256 integer bins). 0..8.

    Examples
    --------
    >>> import numpy as np
    >>> entropy(np.array([[0, 255], [255, 0]], dtype=np.uint8))
    1.0
    """
    g = _gray(gray, "gray")
    return _entropy_counts(np.bincount(_bins(g), minlength=LEVELS))


def _sf(g: np.ndarray) -> float:
    mn = g.size
    rf2 = np.square(np.diff(g, axis=1)).sum() / mn  # row frequency: horizontally adjacent pairs
    cf2 = np.square(np.diff(g, axis=0)).sum() / mn  # column frequency: vertically adjacent pairs
    return float(math.sqrt(rf2 + cf2))


def spatial_frequency(gray) -> float:
    """Spatial frequency SF = sqrt(RF^2 + CF^2).

    Parameters
    ----------
    gray : (H, W) float or integer ndarray, or (H, W, 3) uint8 ndarray
        Gray values on 0..255 (M = H rows, N = W columns).

    Returns
    -------
    sf : float
        ``RF^2 = sum_{i, j >= 1} (F(i, j) - F(i, j-1))^2 / (M N)`` and
        ``CF^2 = sum_{i >= 1, j} (F(i, j) - F(i-1, j))^2 / (M N)``: SPEC 11 divides
        both by M N, not by the number of pixel pairs (M (N-1), (M-1) N).

    References
    ----------
    Eskicioglu and Fisher 1995.

    Examples
    --------
    >>> import numpy as np
    >>> spatial_frequency(np.array([[0.0, 2.0]]))   # RF^2 = 4 / 2, CF^2 = 0
    1.4142135623730951
    """
    return _sf(_gray(gray, "gray"))


def standard_deviation(gray) -> float:
    """Population standard deviation SD of the gray values.

    Parameters
    ----------
    gray : (H, W) float or integer ndarray, or (H, W, 3) uint8 ndarray

    Returns
    -------
    sd : float
        ``sqrt(mean((F - mean(F))^2))`` (divides by M N, ``ddof=0``).

    Examples
    --------
    >>> import numpy as np
    >>> standard_deviation(np.array([[0.0, 2.0]]))
    1.0
    """
    return float(np.std(_gray(gray, "gray")))


def _ag(g: np.ndarray) -> float:
    dx = np.diff(g, axis=1, append=g[:, -1:])  # F(i, j+1) - F(i, j); last column replicated -> 0
    dy = np.diff(g, axis=0, append=g[-1:, :])  # F(i+1, j) - F(i, j); last row replicated -> 0
    return float(np.sqrt((dx * dx + dy * dy) / 2.0).mean())


def average_gradient(gray) -> float:
    """Average gradient AG: mean over all pixels of ``sqrt((dx^2 + dy^2) / 2)``.

    Parameters
    ----------
    gray : (H, W) float or integer ndarray, or (H, W, 3) uint8 ndarray

    Returns
    -------
    ag : float
        Forward differences ``dx = F(i, j+1) - F(i, j)``, ``dy = F(i+1, j) - F(i, j)``
        on the image padded by replicating its last column / row, so dx is 0 in
        the last column and dy in the last row; the mean is over all M N pixels.
        (SPEC 11 says "last row / column replicated"; we read it as padding the
        image, not as copying the second-to-last difference.)

    Examples
    --------
    >>> import numpy as np
    >>> average_gradient(np.array([[0.0, 2.0]]))   # dx = (2, 0), dy = (0, 0)
    0.7071067811865476
    """
    return _ag(_gray(gray, "gray"))


# --------------------------------------------------------------------------- information metrics


def mutual_information(a, b) -> float:
    """Mutual information I(A; B) of two images, in bits.

    Parameters
    ----------
    a, b : (H, W) float or integer ndarray, or (H, W, 3) uint8 ndarray
        Same height and width; colour images are turned to BT.601 gray.

    Returns
    -------
    mi : float
        ``sum p(a, b) log2(p(a, b) / (p(a) p(b)))`` over the 256 x 256 joint
        histogram (bins ``floor(clip(g, 0, 255))``) = H(A) + H(B) - H(A, B) >= 0.

    Examples
    --------
    >>> import numpy as np
    >>> a = np.array([[0, 255], [255, 0]], dtype=np.uint8)
    >>> mutual_information(a, a)
    1.0
    """
    _same_size(a, "a", b, "b")
    return _mi_bins(_bins(_gray(a, "a")), _bins(_gray(b, "b")))


def _fusion_mi(mis: list) -> float:
    """MI = (2 / K) sum_k I(S_k; F) from the K values I(S_k; F)."""
    return 2.0 / len(mis) * sum(mis)


def _qmi(mis: list, src_bins: list, f_bins: np.ndarray) -> float:
    """QMI = (4 / K) sum_k I(S_k; F) / (H(S_k) + H(F)); a 0 / 0 term counts 0."""
    hf = _entropy_counts(np.bincount(f_bins, minlength=LEVELS))
    total = 0.0
    for mi, s in zip(mis, src_bins):
        den = _entropy_counts(np.bincount(s, minlength=LEVELS)) + hf
        total += mi / den if den > 0 else 0.0
    return 4.0 / len(src_bins) * total


def fusion_mi(sources, fused) -> float:
    """Fusion mutual information MI = (2 / K) sum_k I(S_k; F), in bits.

    Parameters
    ----------
    sources : sequence of K (H, W) or (H, W, 3) ndarray
    fused : (H, W) or (H, W, 3) ndarray

    Returns
    -------
    mi : float
        I(A; F) + I(B; F) for K = 2 (see :func:`mutual_information` for the
        binning).

    Raises
    ------
    TexfuseError
        If ``sources`` is empty or a source's height and width differ from ``fused``'s.
    """
    sources = _sources(sources, fused)
    f_bins = _bins(_gray(fused, "fused"))
    return _fusion_mi([_mi_bins(_bins(_gray(s, f"sources[{k}]")), f_bins) for k, s in enumerate(sources)])


def qmi(sources, fused) -> float:
    """Normalised mutual information Q_MI = (4 / K) sum_k I(S_k; F) / (H(S_k) + H(F)).

    Parameters
    ----------
    sources : sequence of K (H, W) or (H, W, 3) ndarray
    fused : (H, W) or (H, W, 3) ndarray

    Returns
    -------
    q : float
        In 0..2 (each term is at most 1/2, as I(S; F) <= min(H(S), H(F))); 2 when
        F equals every source and is not constant.
        A term whose S_k and F are both constant (0 / 0) counts 0, as it does
        when only one of them is constant (I = 0).

    Raises
    ------
    TexfuseError
        If ``sources`` is empty or a source's height and width differ from ``fused``'s.

    References
    ----------
    Hossny, Nahavandi and Creighton 2008 (the K = 2 case).
    """
    sources = _sources(sources, fused)
    f_bins = _bins(_gray(fused, "fused"))
    src_bins = [_bins(_gray(s, f"sources[{k}]")) for k, s in enumerate(sources)]
    return _qmi([_mi_bins(s, f_bins) for s in src_bins], src_bins, f_bins)


# --------------------------------------------------------------------------- Q^AB/F


def _gradient_sums(f: np.ndarray, s: np.ndarray, top: int, m: int) -> tuple:
    """Sums over rows top..top+m-1 of the gray block ``f`` (n, W) and the sources' ``s`` (K, n, W).

    (rf2, cf2, ag, q_num, q_den): the squared differences to the right and
    downwards, the average-gradient terms, and Q^AB/F's numerator and
    denominator summed over the K sources (``_kernels.metrics.gradient_rows``,
    row by row on the shared pool; the rows' sums then added by NumPy).
    """
    from ._kernels.metrics import gradient_rows
    from ._threads import in_parallel

    rows = np.empty((3, m))
    q = np.empty((2, s.shape[0], m))
    in_parallel(gradient_rows, m, top, np.ascontiguousarray(f), np.ascontiguousarray(s), _QABF_CONSTANTS,
                rows[0], rows[1], rows[2], q[0], q[1], min_chunk=4)
    rf2, cf2, ag = (float(r.sum()) for r in rows)
    return rf2, cf2, ag, float(q[0].sum()), float(q[1].sum())


def _qabf(src_gray: list, f_gray: np.ndarray) -> float:
    *_, num, den = _gradient_sums(f_gray, np.stack(src_gray), 0, f_gray.shape[0])
    return num / den if den > 0 else float("nan")


def qabf(sources, fused) -> float:
    """Xydeas-Petrovic edge-preservation metric Q^AB/F, generalised to K sources.

    Parameters
    ----------
    sources : sequence of K (H, W) or (H, W, 3) ndarray
    fused : (H, W) or (H, W, 3) ndarray

    Returns
    -------
    q : float
        ``sum_k sum_p Q^{S_k F}(p) g_k(p) / sum_k sum_p g_k(p)``, where
        ``Q^{SF} = Gamma_g / (1 + exp(kappa_g (G - sigma_g))) *
        Gamma_a / (1 + exp(kappa_a (A - sigma_a)))``,
        ``G = g_F / g_S if g_S > g_F else g_S / g_F`` (1 where both are 0; the
        weight is 0 there), ``A = 1 - |alpha_S - alpha_F| / (pi / 2)``,
        ``g = sqrt(s_x^2 + s_y^2)`` and ``alpha = atan(s_y / s_x)`` (pi/2 where
        ``s_x = 0``, whatever the sign of ``s_y``; the angle difference is not
        wrapped) from 3 x 3 Sobel filters with replicated borders (SPEC 11 does
        not fix the border; ``s_x`` is the derivative to the right, ``s_y``
        downwards). Constants: Gamma_g = 0.9994, kappa_g = -15, sigma_g = 0.5,
        Gamma_a = 0.9879, kappa_a = -22, sigma_a = 0.8, so the ceiling (F equal to
        every source) is :data:`QABF_CEILING` = 0.9748, not 1. NaN when no source
        has an edge anywhere (the weights sum to 0).

    Raises
    ------
    TexfuseError
        If ``sources`` is empty or a source's height and width differ from ``fused``'s.

    References
    ----------
    Xydeas and Petrovic 2000.

    Examples
    --------
    >>> import numpy as np
    >>> a = np.tile(np.arange(8, dtype=np.uint8) * 30, (8, 1))
    >>> round(qabf([a, a], a), 4)
    0.9748
    """
    sources = _sources(sources, fused)
    return _qabf([_gray(s, f"sources[{k}]") for k, s in enumerate(sources)], _gray(fused, "fused"))


# --------------------------------------------------------------------------- against a reference


def _rgb_pair(reference, image) -> tuple[np.ndarray, np.ndarray]:
    from .images import as_image, to_rgb8

    ref = to_rgb8(as_image(reference, "reference"))
    img = to_rgb8(as_image(image, "image"))
    _same_size(reference, "reference", image, "image")
    return ref, img


def psnr(reference, image) -> float:
    """Peak signal-to-noise ratio of ``image`` against ``reference``, in dB, on the colour images.

    Parameters
    ----------
    reference, image : (H, W, 3) or (H, W) uint8 ndarray
        Same height and width; a gray image is replicated to 3 channels.

    Returns
    -------
    psnr : float
        ``10 log10(255^2 / MSE)`` with the MSE over all pixels and channels
        (as ``skimage.metrics.peak_signal_noise_ratio(..., data_range=255)``);
        ``inf`` for identical images.
    """
    ref, img = _rgb_pair(reference, image)
    mse = float(np.mean(np.square(ref.astype(np.float64) - img.astype(np.float64))))
    return float("inf") if mse == 0 else 10.0 * math.log10(255.0 ** 2 / mse)


def ssim(reference, image) -> float:
    """Structural similarity of ``image`` to ``reference`` on the colour images.

    Parameters
    ----------
    reference, image : (H, W, 3) or (H, W) uint8 ndarray
        Same height and width, at least 7 x 7 (scikit-image's default window);
        a gray image is replicated to 3 channels.

    Returns
    -------
    ssim : float
        ``skimage.metrics.structural_similarity(reference, image, channel_axis=-1,
        data_range=255)``: mean over the channels of the mean SSIM map
        (7 x 7 uniform window).
    """
    ref, img = _rgb_pair(reference, image)
    if min(ref.shape[:2]) < 7:
        raise TexfuseError(f"SSIM needs images of at least 7 x 7 pixels, `reference` has shape {np.shape(reference)}")
    from skimage.metrics import structural_similarity

    return float(structural_similarity(ref, img, channel_axis=-1, data_range=255))


# --------------------------------------------------------------------------- all at once


def fusion_metrics(sources, fused, reference=None, *, block_rows: int | None = None) -> dict:
    """Every SPEC 11 metric of a fusion result, as a JSON-friendly dict.

    Parameters
    ----------
    sources : sequence of K (H, W, 3) or (H, W) uint8 ndarray
        The source images S_1..S_K.
    fused : (H, W, 3) or (H, W) uint8 ndarray
        The fused image F, same height and width as the sources.
    reference : (H, W, 3) or (H, W) uint8 ndarray, optional
        A ground-truth image; adds PSNR and SSIM of ``fused`` against it.
    block_rows : int, optional
        The images are taken ``block_rows`` rows at a time (with one row of
        context above and below), so the working memory is that of a few
        such blocks, not of K + 1 float images; the sums are the same as
        the single-image functions' up to rounding. Default: blocks of
        about 2^18 pixels.

    Returns
    -------
    metrics : dict of str -> float
        ``EN, SF, SD, AG`` of F and ``MI, QMI, QABF`` of the sources and F, all on
        the BT.601 gray images (float64, 0..255); with ``reference`` also ``PSNR``
        and ``SSIM`` on the colour images. Plain Python floats; QABF may be NaN
        (no edges in any source) and PSNR inf (identical images).

    Raises
    ------
    TexfuseError
        If ``sources`` is empty or an image's height and width differ from ``fused``'s.

    Examples
    --------
    >>> import numpy as np
    >>> a = np.tile(np.arange(8, dtype=np.uint8) * 30, (8, 1))
    >>> sorted(fusion_metrics([a, a.T], a))
    ['AG', 'EN', 'MI', 'QABF', 'QMI', 'SD', 'SF']
    """
    sources = _sources(sources, fused)
    for k, image in enumerate([fused, *sources]):  # shape and dtype before any work (values block by block)
        name = "fused" if k == 0 else f"sources[{k - 1}]"
        arr = np.asarray(image)
        if arr.ndim not in (2, 3) or arr.shape[0] == 0 or arr.shape[1] == 0:
            raise TexfuseError(f"`{name}` must be a non-empty (H, W) or (H, W, 3) image, got shape {arr.shape}")
        _gray(arr[:1], name)
    if reference is not None:
        _same_size(reference, "reference", fused, "fused")
    acc = _Accumulator(len(sources))
    height, width = np.shape(fused)[:2]
    block_rows = max(16, (1 << 18) // max(width, 1)) if block_rows is None else max(1, int(block_rows))
    for r0 in range(0, height, block_rows):
        acc.add_rows(sources, fused, r0, min(height, r0 + block_rows))
    out = acc.metrics()
    if reference is not None:
        out["PSNR"] = psnr(reference, fused)
        out["SSIM"] = ssim(reference, fused)
    return out
