"""The quality mode: a multi-focus fusion beyond the paper (``fuse(mode="quality")``).

The paper's stage 1 keeps, at each pixel, the gray value nearest its
neighbours' mean; stage 4 then takes whole watershed regions from one input.
Where a region straddles a focus boundary, half of it comes from the blurred
input. This mode decides per pixel which input is in focus, with a test that
is exact for inputs that are blurred copies of one sharp image:

1. **Blur scale.** If input j is input k blurred, ``x_j ~ G_s * x_k`` where k
   is sharp. The scale s is the one that makes
   ``sum_p min_k sum_{j != k} (x_j - G_s x_k)^2`` least, over a sample of
   rows (a coarse search in log s, then a golden-section refinement).
2. **Focus decision against the blurred composite.** Start from the mean of
   the inputs as composite F. Blur it, ``P = G_s * F``: a blurred input then
   matches P and the sharp one deviates from it by its detail. Each pixel
   takes the input whose deviation ``e_k = (x_k - P)^2`` is largest: per pixel
   where the largest beats the second by more than ``tau``, else by the sum of
   e_k over the 3 x 3 neighbourhood (flat areas, where any choice is nearly
   right, follow their neighbours). F is then gathered from that decision and
   the step repeated; because P is the blur of the (now nearly right)
   composite and not of each input, pixels next to a focus boundary are not
   misled by the sharp detail across it. ``tau = max(0.5, confidence * n)``,
   n the median of the smallest e_k (the noise and model-error level).
3. **Regions.** The paper's watershed (``texfuse.segmentation.segment``) cuts
   the fused image into regions; a region that straddles a focus boundary
   is split into one region per input it took pixels from (such a part need
   not be connected). So every region takes all of its pixels from one input,
   ``choice``, and ``fused`` equals ``gather(colour, labels, choice)`` (with
   ``feather > 0`` blended across region borders, as in the paper mode).
   GLCM contrast and entropy (``texfuse.glcm.RegionIndex``) describe them.

``intermediate`` and ``source_map`` are the pixel decision of step 2 (the
stage-1 result of this mode); without feathering ``fused`` is the same image.

With ``valid`` masks (inputs aligned to input 0), a pixel never takes an input
that is not valid there: that input's deviation is not compared and counts 0
in its neighbours' 3 x 3 sums; the blur-scale sample leaves out the pixels
where any input is not valid (a blurred value next to such an area still sees
the area's data within the blur's reach).

The model is focus: inputs that differ in exposure or lighting deviate from
the composite everywhere, and the mode then picks by brightness as much as by
detail. For those, the paper mode (or an exposure fusion) is the better tool.

Options read (``fuse``'s keyword arguments): ``seg_method``,
``smooth_passes``, ``seg_levels``, ``arrow_threshold``, ``dam_width``,
``min_region`` (step 3's watershed), ``glcm_levels``, ``distances``,
``angles`` (the features), ``feather``; and the mode's own ``confidence``
(default 32) and ``blur_sigma`` (None: estimated). ``pixel_rule``, ``seed`` and
``select`` are the paper's stage-1 and stage-4 rules and are not used.
"""

from __future__ import annotations

import math

import numpy as np

from ._kernels import quality as _k
from ._threads import in_parallel
from .errors import TexfuseError

#: defaults of the mode's own options
CONFIDENCE = 32.0
SIGMA_RANGE = (0.3, 8.0)
#: Gaussian support in standard deviations, as scipy.ndimage.gaussian_filter's default
TRUNCATE = 4.0
#: rows of the blur-scale sample aim at about this many pixels
SAMPLE_PIXELS = 1 << 14
#: points of the coarse search in log sigma, and the tolerance of the fine one (in log sigma)
GRID = 6
LOG_TOL = 0.003
TAU_FLOOR = 0.5
PASSES = 3
#: images up to this many pixels run each kernel in one call (thread hand-off costs more than it saves)
SERIAL_PIXELS = 1 << 18


def _rows(kernel, H: int, W: int, *args) -> None:
    """``kernel(0, H, *args)`` at once for a small image, else in bands of rows on the shared pool."""
    if H * W <= SERIAL_PIXELS:
        kernel(0, H, *args)
    else:
        in_parallel(kernel, H, *args, tasks_per_thread=4, min_chunk=max(8, SERIAL_PIXELS // (8 * W)))


def gaussian_taps(sigma: float) -> np.ndarray:
    """Normalised 1-D Gaussian taps of radius ``int(4 sigma + 0.5)``, as scipy.ndimage.gaussian_filter."""
    radius = int(TRUNCATE * float(sigma) + 0.5)
    x = np.arange(-radius, radius + 1, dtype=np.float64)
    taps = np.exp(-0.5 * (x / sigma) ** 2) if sigma > 0 else (x == 0).astype(np.float64)
    return taps / taps.sum()


def blur(image: np.ndarray, sigma: float, rows: np.ndarray | None = None) -> np.ndarray:
    """2-D Gaussian blur of an (H, W) image (borders as scipy's ``reflect``), float32.

    With ``rows`` (int64 row indices) only those output rows are computed:
    returns (len(rows), W). Equals ``scipy.ndimage.gaussian_filter(image,
    sigma, mode="reflect")`` to float32 rounding.
    """
    src = np.ascontiguousarray(image)
    H, W = src.shape
    taps = gaussian_taps(sigma).astype(np.float32)
    rows = np.arange(H, dtype=np.int64) if rows is None else np.ascontiguousarray(rows, dtype=np.int64)
    out = np.empty((rows.shape[0], W), dtype=np.float32)
    _rows(_k.blur_rows, rows.shape[0], W, src, rows, taps, out)
    return out


def _sample_rows(H: int, W: int) -> np.ndarray:
    step = max(1, (H * W) // SAMPLE_PIXELS)
    step = min(step, max(1, H // 8))  # at least about 8 rows
    return np.arange(step // 2, H, step, dtype=np.int64)


def blur_cost(gray: np.ndarray, sigma: float, rows: np.ndarray, valid=None) -> float:
    """Mean over the pixels of rows ``rows`` of ``min_k sum_{j != k} (x_j - G_sigma x_k)^2``.

    gray : (K, H, W) float64; rows : int64 row indices; pixels where an input
    is not valid are left out (0 when none is left).
    """
    K, H, W = gray.shape
    has_valid = valid is not None
    vmask = valid if has_valid else np.ones((1, 1, 1), dtype=np.bool_)
    total, count = _k.blur_cost(gray, rows, gaussian_taps(sigma), vmask, has_valid,
                                np.empty(W, dtype=np.float64), np.empty((K, W), dtype=np.float64))
    return total / count if count else 0.0


def estimate_blur(gray: np.ndarray, valid=None, bounds=SIGMA_RANGE) -> float:
    """The Gaussian scale s that best explains the blurred inputs as blurs of the sharp one.

    Minimises :func:`blur_cost` over ``s`` in ``bounds``: first on ``GRID``
    points spaced evenly in log s, then by Brent's bounded search
    (``scipy.optimize.minimize_scalar``) between the neighbours of the best
    one, to about 0.3 % of s.

    Returns
    -------
    sigma : float
    """
    from scipy.optimize import minimize_scalar

    K, H, W = gray.shape
    rows = _sample_rows(H, W)
    cost = lambda g: blur_cost(gray, math.exp(g), rows, valid)  # noqa: E731
    grid = np.linspace(math.log(bounds[0]), math.log(bounds[1]), GRID)
    costs = [cost(g) for g in grid]
    b = int(np.argmin(costs))
    a, c = grid[max(b - 1, 0)], grid[min(b + 1, GRID - 1)]
    found = minimize_scalar(cost, bounds=(a, c), method="bounded", options={"xatol": LOG_TOL})
    best = found.x if found.fun <= costs[b] else grid[b]
    return float(math.exp(best))


def focus_decision(gray: np.ndarray, valid=None, sigma: float | None = None,
                   confidence: float = CONFIDENCE, passes: int = PASSES) -> tuple[np.ndarray, dict]:
    """The input in focus at every pixel (steps 1-2 of the module docstring).

    Parameters
    ----------
    gray : (K, H, W) float64
        BT.601 gray of the inputs, 0..255.
    valid : (K, H, W) bool, optional
        False where input k has no data; such a pixel never takes input k.
    sigma : float, optional
        The blur scale; default :func:`estimate_blur`.
    confidence : float
        ``tau = max(0.5, confidence * n)``, n the median smallest deviation.
    passes : int
        Decision passes (the first uses the mean of the inputs as composite).

    Returns
    -------
    choice : (H, W) int32
    info : dict
        ``sigma``, ``tau``, ``noise`` (n).
    """
    K, H, W = gray.shape
    gray = np.ascontiguousarray(gray, dtype=np.float64)
    has_valid = valid is not None
    vmask = np.ascontiguousarray(valid, dtype=np.bool_) if has_valid else np.ones((1, 1, 1), dtype=np.bool_)
    if sigma is None:
        sigma = estimate_blur(gray, valid)
    composite = np.empty((H, W), dtype=np.float32)
    _rows(_k.valid_mean, H, W, gray, vmask, has_valid, composite)
    choice = np.empty((H, W), dtype=np.int32)
    tau = math.inf
    noise = 0.0
    for p in range(passes):
        predicted = blur(composite, sigma)
        if p == 1:  # the noise level, once the composite is nearly right
            step = max(1, int(math.sqrt(H * W / 1e6)))  # a median over about a million pixels
            rows = np.arange(0, H, step, dtype=np.int64)
            least = np.empty((rows.shape[0], W), dtype=np.float32)
            _rows(_k.least_deviation, rows.shape[0], W, gray, predicted, vmask, has_valid, rows, least)
            noise = float(np.median(least[:, ::step]))
            tau = max(TAU_FLOOR, confidence * noise)
        # the decision, and the composite of the next pass gathered from it (the blur has read this one)
        _rows(_k.decide, H, W, gray, predicted, vmask, has_valid, tau, p > 0, choice, composite)
    return choice, {"sigma": float(sigma), "tau": float(tau), "noise": noise}


def split_regions(labels: np.ndarray, choice: np.ndarray, K: int) -> tuple[np.ndarray, np.ndarray]:
    """Regions = (watershed region, chosen input) pairs, renumbered 0..R-1 in raster order of first pixel.

    Returns (labels (H, W) int32, region_choice (R,) int64).
    """
    from .segmentation import renumber

    H, W = labels.shape
    n_keys = (int(labels.max()) + 1) * K
    if n_keys >= 2**31:
        raise TexfuseError(f"too many regions to split ({n_keys} region-input pairs)")
    keys = np.empty((H, W), dtype=np.int32)
    _rows(_k.region_keys, H, W, labels, choice, K, keys)
    out, count = renumber(keys, n_keys)
    region_choice = np.empty(count, dtype=np.int64)
    region_choice[out.ravel()] = (keys.ravel() % K)  # every pixel of a region has the same key
    return out, region_choice


def _check_valid(valid, shape):
    if valid is None:
        return None
    valid = np.asarray(valid)
    if valid.shape != shape or valid.dtype != np.bool_:
        raise TexfuseError(f"`valid` must be a (K, H, W) bool array of shape {shape}, "
                           f"got {valid.dtype} shape {valid.shape}")
    return np.ascontiguousarray(valid)


def check_options(options: dict) -> tuple[float, float | None]:
    """The mode's own options (``confidence``, ``blur_sigma``), checked."""
    from .params import FusionParams, check_value

    return (check_value(FusionParams, "confidence", options.get("confidence", CONFIDENCE)),
            check_value(FusionParams, "blur_sigma", options.get("blur_sigma", None)))


def fuse_quality(gray, colour, valid=None, *, options, timed) -> dict:
    """The quality mode on prepared stacks (``fuse(mode="quality")`` calls this).

    Parameters
    ----------
    gray : (K, H, W) float64
        BT.601 gray of the inputs, 0..255 (``pixel_fusion._prepare``).
    colour : (K, H, W, 3) uint8
    valid : (K, H, W) bool, optional
        False where input k has no data (after alignment); such a pixel never
        takes input k. Input 0 must be valid everywhere.
    options : dict
        ``fuse``'s keyword arguments; see the module docstring for the ones read.
    timed : callable
        ``timed(name)`` is a context manager recording a stage's time.

    Returns
    -------
    dict
        ``intermediate`` (H, W, 3) uint8 and ``source_map`` (H, W) int32: the
        pixel focus decision; ``labels`` (H, W) int32 0..R-1, ``dams`` (H, W)
        bool (the watershed's closed dams), ``choice`` (R,) int64,
        ``contrast``, ``entropy`` (K, R) float64, ``fused`` (H, W, 3) uint8, and
        ``quality`` (the estimated ``sigma``, ``tau`` and ``noise``).
    """
    from .glcm import RegionIndex, offsets, quantise_gray
    from .pixel_fusion import gather
    from .region_fusion import fused_texture
    from .segmentation import segment

    gray = np.asarray(gray)
    K, H, W = gray.shape
    valid = _check_valid(valid, gray.shape)
    if valid is not None and not valid[0].all():
        raise TexfuseError("`valid[0]` must be True everywhere: input 0 is the reference")
    confidence, sigma = check_options(options)
    with timed("pixel fusion"):
        source_map, info = focus_decision(gray, valid, sigma, confidence)
        intermediate = gather(colour, source_map)
    with timed("segmentation"):
        seg_gray = np.empty((H, W), dtype=np.float64)
        _rows(_k.gather_gray, H, W, gray, source_map, seg_gray)
        seg = segment(seg_gray, method=options.get("seg_method", "arrows"),
                      smooth_passes=options.get("smooth_passes", 2), levels=options.get("seg_levels", 20),
                      arrow_threshold=options.get("arrow_threshold", 2), dam_width=options.get("dam_width", 1),
                      min_region=options.get("min_region", None))
        del seg_gray
        labels, choice = split_regions(seg.labels, source_map, K)
    with timed("glcm"):
        levels = options.get("glcm_levels", 256)
        offs = offsets(options.get("distances", (1,)), options.get("angles", (0.0,)))
        contrast, entropy = RegionIndex(labels).features(quantise_gray(gray, levels), levels, offs)
    with timed("region choice"):
        feather = float(options.get("feather", 0.0))
        fused = intermediate.copy() if feather <= 0 else fused_texture(colour, labels, choice, feather)
    return {"intermediate": intermediate, "source_map": source_map, "labels": labels, "dams": seg.dams,
            "choice": choice, "contrast": contrast, "entropy": entropy, "fused": fused, "quality": info}
