"""Classic fusion methods, for comparison with ``texfuse.fuse`` (they are not the paper's method).

Every function takes the images ``texfuse.fuse`` takes (a sequence of K >= 2
(H, W) / (H, W, 3) uint8 or uint16 arrays of one size, or a (K, H, W[, 3])
stack) and returns the fused (H, W, 3) uint8 image. Gray inputs come back
replicated to three channels, 16-bit ones divided by 257, as in ``fuse``.

- :func:`average`: the mean colour of the inputs.
- :func:`maximum`: each pixel from the input with the largest BT.601 gray.
- :func:`laplacian_pyramid`: choose-max of Laplacian coefficients (Burt and
  Adelson 1983; Burt and Kolczynski 1993).
- :func:`dwt`: choose-max of wavelet detail coefficients (Li, Manjunath and
  Mitra 1995); needs PyWavelets (``pip install "texfuse[wavelets]"``).
- :func:`gff`: guided-filter fusion (Li, Kang and Hu 2013).

Where several inputs could be chosen, the decision is made on the gray images
and applied to all three colour channels, so that no pixel mixes the colour
of one input with the structure of another.

References
----------
.. [1] Burt, P. J. and Adelson, E. H. "The Laplacian pyramid as a compact image
   code." IEEE Trans. Communications 31(4), 532-540, 1983.
.. [2] Li, H., Manjunath, B. S. and Mitra, S. K. "Multisensor image fusion using
   the wavelet transform." Graphical Models and Image Processing 57(3), 1995.
.. [3] Li, S., Kang, X. and Hu, J. "Image fusion with guided filtering." IEEE
   Trans. Image Processing 22(7), 2864-2875, 2013.
.. [4] He, K., Sun, J. and Tang, X. "Guided image filtering." IEEE Trans.
   PAMI 35(6), 1397-1409, 2013.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage as ndi

from .errors import TexfuseError

METHODS = ("average", "maximum", "laplacian_pyramid", "dwt", "gff")


def _stacks(images):
    """(K, H, W) float64 gray and (K, H, W, 3) uint8 colour stacks of checked inputs."""
    from .pixel_fusion import _prepare

    return _prepare(images)


def _to_u8(image: np.ndarray) -> np.ndarray:
    """A float image on 0..255 rounded and clipped to uint8."""
    return np.clip(np.rint(image), 0, 255).astype(np.uint8)


# --------------------------------------------------------------------------- pixel rules


def average(images) -> np.ndarray:
    """Mean colour of the inputs, rounded: ``rint(sum_k I_k / K)``.

    Parameters
    ----------
    images : sequence of K >= 2 (H, W) or (H, W, 3) uint8 / uint16 arrays

    Returns
    -------
    fused : (H, W, 3) uint8

    Examples
    --------
    >>> import numpy as np
    >>> a = np.zeros((1, 2), np.uint8); b = np.full((1, 2), 10, np.uint8)
    >>> average([a, b])[0, 0].tolist()
    [5, 5, 5]
    """
    _, colour = _stacks(images)
    return _to_u8(colour.mean(axis=0, dtype=np.float64))


def maximum(images) -> np.ndarray:
    """Each pixel, in colour, from the input with the largest BT.601 gray value (ties: lowest k).

    Parameters
    ----------
    images : sequence of K >= 2 (H, W) or (H, W, 3) uint8 / uint16 arrays

    Returns
    -------
    fused : (H, W, 3) uint8
    """
    from .pixel_fusion import gather

    gray, colour = _stacks(images)
    return gather(colour, np.argmax(gray, axis=0).astype(np.int32))


# --------------------------------------------------------------------------- Laplacian pyramid

_BINOMIAL = np.array([1.0, 4.0, 6.0, 4.0, 1.0]) / 16.0  # Burt and Adelson's 5-tap kernel (a = 0.375)


def _blur5(image: np.ndarray) -> np.ndarray:
    """Separable 5-tap binomial filter over the first two axes, borders mirrored."""
    out = ndi.correlate1d(image, _BINOMIAL, axis=0, mode="mirror")
    return ndi.correlate1d(out, _BINOMIAL, axis=1, mode="mirror")


def _down(image: np.ndarray) -> np.ndarray:
    return _blur5(image)[::2, ::2]


def _up(image: np.ndarray, shape) -> np.ndarray:
    """Expand to ``shape`` (the first two axes): zeros between samples, then 4 x the 5-tap filter."""
    out = np.zeros(tuple(shape[:2]) + image.shape[2:], dtype=image.dtype)
    out[::2, ::2] = image
    return 4.0 * _blur5(out)


def _pyramid_levels(h: int, w: int, levels: int | None) -> int:
    most = 0
    while min(h, w) >> (most + 1) >= 8:  # the coarsest level keeps at least 8 pixels a side
        most += 1
    return most if levels is None else max(0, min(int(levels), most))


def laplacian_pyramid(images, levels: int | None = None) -> np.ndarray:
    """Laplacian-pyramid fusion: per level, each coefficient from the input whose gray one is largest in magnitude.

    Each input's colour image is decomposed into a Laplacian pyramid (5-tap
    binomial kernel, mirrored borders; Burt and Adelson 1983). At every band
    level and pixel the input with the largest ``|L_k|`` of the gray pyramid
    is chosen (ties: lowest k) and its three colour coefficients are taken; the
    coarsest (Gaussian) level is the mean of the inputs. The fused pyramid is
    then collapsed. With equal inputs the result is that input.

    Parameters
    ----------
    images : sequence of K >= 2 (H, W) or (H, W, 3) uint8 / uint16 arrays
    levels : int, optional
        Band levels; default: as many as keep the coarsest level at least 8
        pixels on its shorter side (0 for smaller images: then the result is
        the mean).

    Returns
    -------
    fused : (H, W, 3) uint8
    """
    gray, colour = _stacks(images)
    K, H, W = gray.shape
    n = _pyramid_levels(H, W, levels)
    # (H, W, K, 4): gray and the three colour channels of every input, filtered together
    stack = np.concatenate([gray[..., None], colour.astype(np.float64)], axis=-1).transpose(1, 2, 0, 3)
    bands = []
    current = stack
    for _ in range(n):
        low = _down(current)
        bands.append(current - _up(low, current.shape))
        current = low
    fused = current[:, :, :, 1:].mean(axis=2)  # the coarsest level: mean of the inputs
    for band in reversed(bands):
        pick = np.argmax(np.abs(band[:, :, :, 0]), axis=2)  # (h, w): lowest k on ties
        chosen = np.take_along_axis(band[:, :, :, 1:], pick[:, :, None, None], axis=2)[:, :, 0]
        fused = _up(fused, band.shape) + chosen
    return _to_u8(fused)


# --------------------------------------------------------------------------- wavelets


def dwt(images, wavelet: str = "db2", levels: int = 3) -> np.ndarray:
    """Discrete-wavelet fusion: detail coefficients of largest gray magnitude, mean approximation.

    Each colour channel of each input is decomposed by ``pywt.wavedec2``
    (``mode="symmetric"``). At every detail coefficient the input whose gray
    coefficient is largest in magnitude is chosen (ties: lowest k) and its
    colour coefficients are taken; the approximation band is the mean of the
    inputs. The result is cropped to (H, W) after ``pywt.waverec2``.

    Parameters
    ----------
    images : sequence of K >= 2 (H, W) or (H, W, 3) uint8 / uint16 arrays
    wavelet : str
        A PyWavelets wavelet name (default ``"db2"``).
    levels : int
        Decomposition levels, at most ``pywt.dwt_max_level`` of the image
        (smaller images use fewer; 0 levels gives the mean).

    Returns
    -------
    fused : (H, W, 3) uint8

    Raises
    ------
    TexfuseError
        If PyWavelets is not installed (with the install hint) or ``wavelet`` is unknown.
    """
    try:
        import pywt
    except ImportError:  # pragma: no cover - the test extra installs it
        raise TexfuseError('the DWT baseline needs PyWavelets: pip install "texfuse[wavelets]"') from None
    if wavelet not in pywt.wavelist(kind="discrete"):
        raise TexfuseError(f"`wavelet` must be a discrete PyWavelets wavelet, got {wavelet!r}")
    gray, colour = _stacks(images)
    K, H, W = gray.shape
    n = max(0, min(int(levels), pywt.dwt_max_level(min(H, W), pywt.Wavelet(wavelet).dec_len)))
    if n == 0:
        return average(colour)
    stack = np.concatenate([gray[..., None], colour.astype(np.float64)], axis=-1)  # (K, H, W, 4)
    coeffs = pywt.wavedec2(stack, wavelet, mode="symmetric", level=n, axes=(1, 2))
    fused = [coeffs[0][:, :, :, 1:].mean(axis=0)]
    for bands in coeffs[1:]:
        out = []
        for band in bands:  # (K, h, w, 4)
            pick = np.argmax(np.abs(band[..., 0]), axis=0)
            out.append(np.take_along_axis(band[..., 1:], pick[None, :, :, None], axis=0)[0])
        fused.append(tuple(out))
    image = pywt.waverec2(fused, wavelet, mode="symmetric", axes=(0, 1))
    return _to_u8(image[:H, :W])


# --------------------------------------------------------------------------- guided filter fusion


def box_mean(image: np.ndarray, radius: int) -> np.ndarray:
    """Mean over the (2r + 1) x (2r + 1) window of every pixel, clipped at the borders.

    The window holds only in-image pixels and the sum is divided by their
    count, as He et al.'s ``boxfilter(I, r) ./ boxfilter(ones, r)``.

    Parameters
    ----------
    image : (H, W) or (H, W, C) float
    radius : int >= 0

    Returns
    -------
    mean : same shape, float64
    """
    image = np.asarray(image, dtype=np.float64)
    out = image
    for axis in (0, 1):
        n = out.shape[axis]
        c = np.cumsum(out, axis=axis, dtype=np.float64)
        c = np.concatenate([np.zeros_like(np.take(c, [0], axis=axis)), c], axis=axis)
        idx = np.arange(n)
        hi = np.minimum(idx + radius + 1, n)
        lo = np.maximum(idx - radius, 0)
        shape = [1] * out.ndim
        shape[axis] = n
        out = (np.take(c, hi, axis=axis) - np.take(c, lo, axis=axis)) / (hi - lo).reshape(shape)
    return out


def guided_filter(guide: np.ndarray, src: np.ndarray, radius: int, eps: float) -> np.ndarray:
    """He et al.'s guided filter with a gray guide (their Algorithm 1).

    ``a = cov(I, p) / (var(I) + eps)``, ``b = mean(p) - a mean(I)`` over every
    (2r + 1)^2 window (clipped at the borders, :func:`box_mean`), and
    ``q = mean(a) I + mean(b)``.

    Parameters
    ----------
    guide : (H, W) float
        The guidance image I.
    src : (H, W) or (H, W, C) float
        The image p to filter (several channels are filtered with one guide).
    radius : int
    eps : float
        Regularisation, in the units of ``guide`` squared.

    Returns
    -------
    q : same shape as ``src``, float64
    """
    guide = np.asarray(guide, dtype=np.float64)
    src = np.asarray(src, dtype=np.float64)
    g = guide if src.ndim == 2 else guide[..., None]
    mean_i = box_mean(guide, radius)
    var_i = box_mean(guide * guide, radius) - mean_i * mean_i
    if src.ndim == 3:
        mean_i, var_i = mean_i[..., None], var_i[..., None]
    mean_p = box_mean(src, radius)
    cov = box_mean(g * src, radius) - mean_i * mean_p
    a = cov / (var_i + eps)
    b = mean_p - a * mean_i
    return box_mean(a, radius) * g + box_mean(b, radius)


def gff(images, r1: int = 45, eps1: float = 0.3, r2: int = 7, eps2: float = 1e-6) -> np.ndarray:
    """Guided-filter fusion (GFF, Li, Kang and Hu 2013).

    1. Two scales: base ``B_k = I_k * Z`` (31 x 31 mean filter), detail
       ``D_k = I_k - B_k`` (paper eq. 1-2).
    2. Saliency ``S_k = |I_k * L| * g`` (3 x 3 Laplacian of the gray image, then
       a Gaussian of radius 5, sigma 5); weight map ``P_k = 1`` where ``S_k`` is
       the largest (ties: lowest k), else 0 (eq. 3-4).
    3. ``W^B_k = G_{r1, eps1}(P_k, I_k)``, ``W^D_k = G_{r2, eps2}(P_k, I_k)``,
       guided filters with the input's gray image on 0..1 as guide, each set
       normalised to sum to 1 over the inputs (eq. 5-6).
    4. ``F = sum_k W^B_k B_k + sum_k W^D_k D_k`` (eq. 7-8), per colour channel.

    The paper guides colour inputs with the colour image; this one uses its
    BT.601 gray version (a gray guide, so one linear model per window).

    Parameters
    ----------
    images : sequence of K >= 2 (H, W) or (H, W, 3) uint8 / uint16 arrays
    r1, eps1, r2, eps2 : guided-filter radii and regularisations of the base
        and detail weights (the paper's defaults 45, 0.3, 7, 1e-6; eps on the
        0..1 scale).

    Returns
    -------
    fused : (H, W, 3) uint8
    """
    gray, colour = _stacks(images)
    K = gray.shape[0]
    lap = np.array([[0.0, 1.0, 0.0], [1.0, -4.0, 1.0], [0.0, 1.0, 0.0]])
    saliency = np.stack([ndi.gaussian_filter(np.abs(ndi.correlate(g / 255.0, lap, mode="reflect")), 5.0,
                                             mode="reflect", truncate=1.0) for g in gray])
    best = np.argmax(saliency, axis=0)
    base_w = np.empty(gray.shape)
    detail_w = np.empty(gray.shape)
    for k in range(K):
        p = (best == k).astype(np.float64)
        base_w[k] = guided_filter(gray[k] / 255.0, p, r1, eps1)
        detail_w[k] = guided_filter(gray[k] / 255.0, p, r2, eps2)
    for w in (base_w, detail_w):
        np.clip(w, 0.0, None, out=w)  # the filtered weights may ring slightly below 0
        total = w.sum(axis=0)
        w /= np.where(total > 0, total, 1.0)
        w[:, total <= 0] = 1.0 / K
    fused = np.zeros(colour.shape[1:], dtype=np.float64)
    for k in range(K):
        c = colour[k].astype(np.float64)
        base = ndi.uniform_filter(c, size=(31, 31, 1), mode="reflect")
        fused += base_w[k][..., None] * base + detail_w[k][..., None] * (c - base)
    return _to_u8(fused)
