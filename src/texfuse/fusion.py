"""``fuse()``: the image side of the pipeline, SPEC stages 1-4 in order, with timings."""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np

from .errors import TexfuseError
from .glcm import RegionIndex, check_levels, offsets, quantise_gray
from .images import load_images
from .pixel_fusion import RULES, SEEDS, fuse_inputs, prepare
from .progress import ensure
from .progress import timed as timed_stage
from .region_fusion import SELECTS, choose_regions, fused_texture
from .segmentation import check_params, segment


@dataclass
class FusionResult:
    """Everything the image side of the pipeline made.

    Attributes
    ----------
    intermediate : (H, W, 3) uint8
        The intermediate fused (IF) image of stage 1 (gray inputs are
        replicated to three channels, 16-bit ones divided by 257).
    source_map : (H, W) int32
        Index of the input each IF pixel came from (-1 for ``pixel_rule="mean"``).
    labels : (H, W) int32
        Region label of every pixel, 0..R-1 (stage 2).
    dams : (H, W) bool
        The closed dam mask (watershed lines) used for labelling.
    choice : (R,) int64
        The input chosen for each region (stage 4).
    contrast, entropy : (K, R) float64
        GLCM features of every region in every input (stage 3).
    fused : (H, W, 3) uint8
        The final fused texture.
    timings : dict[str, float]
        Seconds per stage.
    params : dict
        The parameters ``fuse`` was called with.
    """

    intermediate: np.ndarray
    source_map: np.ndarray
    labels: np.ndarray
    dams: np.ndarray
    choice: np.ndarray
    contrast: np.ndarray
    entropy: np.ndarray
    fused: np.ndarray
    timings: dict = field(default_factory=dict)
    params: dict = field(default_factory=dict)

    @property
    def count(self) -> int:
        """Number of regions R."""
        return int(self.choice.shape[0])


MODES = ("paper", "quality")


def fuse(images, mode: str = "paper", *, pixel_rule: str = "scan", seed: str = "max",
         seg_method: str = "arrows", smooth_passes: int = 2, seg_levels: int = 20,
         arrow_threshold: int = 2, dam_width: int = 1, min_region: int | None = None,
         glcm_levels: int = 256, distances=(1,), angles=(0.0,), select: str = "both",
         feather: float = 0.0, allow_single: bool = False, progress=None) -> FusionResult:
    """Fuse K texture images of one surface into one texture (SPEC stages 1-4).

    1. pixel fusion (``variance_fuse``) -> the intermediate fused (IF) image;
    2. watershed segmentation (``segment``) of the IF image's gray version;
    3. GLCM contrast and entropy (``glcm_features``) of every region in every
       input's 8-bit gray image;
    4. each region taken, in colour, from the input with the best score
       (``region_fusion.choose_regions``).

    Parameters
    ----------
    images : sequence of K >= 2 images or image paths
        (H, W) / (H, W, 3) / (H, W, 4) uint8 or uint16 arrays, all the same
        size, or paths for ``load_images``.
    mode : {"paper"}
        ``"paper"`` is the method above. ``"quality"`` is reserved for an
        improved mode beyond the paper and is not available yet.
    pixel_rule, seed : see ``variance_fuse`` (``rule``, ``seed``).
    seg_method, smooth_passes, seg_levels, arrow_threshold, dam_width, min_region :
        see ``segment`` (``method``, ..., ``levels``, ...).
    glcm_levels, distances, angles : see ``glcm_features``.
    select : {"both", "contrast", "entropy"}
        Score of stage 4, see ``region_fusion.choose_regions``.
    feather : float
        0 (default) pastes regions as they are; > 0 blends across region
        borders with a Gaussian of that sigma (pixels).
    allow_single : bool
        Accept one image (it then passes through unchanged).
    progress : optional
        A progress object (``texfuse.progress``); one stage per step.

    Returns
    -------
    FusionResult
        Every intermediate, ``.fused`` (H, W, 3) uint8 and ``.timings``.

    Examples
    --------
    >>> from skimage import data, filters  # doctest: +SKIP
    >>> a = data.camera(); b = filters.gaussian(a, 3, preserve_range=True)  # doctest: +SKIP
    >>> fuse([a, b]).fused.shape  # doctest: +SKIP
    (512, 512, 3)
    """
    params = dict(mode=mode, pixel_rule=pixel_rule, seed=seed, seg_method=seg_method,
                  smooth_passes=smooth_passes, seg_levels=seg_levels, arrow_threshold=arrow_threshold,
                  dam_width=dam_width, min_region=min_region, glcm_levels=glcm_levels,
                  distances=[float(d) for d in np.atleast_1d(distances)],
                  angles=[float(a) for a in np.atleast_1d(angles)], select=select, feather=float(feather))
    offs = check_fuse_params(**params)
    progress = ensure(progress)
    timings = {}
    timed = functools.partial(timed_stage, progress, timings)
    with timed("prepare"):
        images = list(images)
        if images and all(isinstance(im, (str, bytes)) or hasattr(im, "__fspath__") for im in images):
            images = load_images(images, allow_single=allow_single)
        stack = prepare(images, allow_single=allow_single)  # 8-bit RGB inputs not copied, no float64 gray stack
        del images
    with timed("pixel fusion"):
        intermediate, source_map, if_gray = fuse_inputs(stack, pixel_rule, seed)
    with timed("segmentation"):  # the IF gray is read from the stack by the source map, never stored
        seg = segment(if_gray, method=seg_method, smooth_passes=smooth_passes, levels=seg_levels,
                      arrow_threshold=arrow_threshold, dam_width=dam_width, min_region=min_region)
        labels, dams = seg.labels, seg.dams
        del if_gray, seg  # the reduced image is not kept
    with timed("glcm"):
        levels = quantise_gray(stack, glcm_levels)  # from the inputs' colours for 8-bit inputs
        contrast, entropy = RegionIndex(labels).features(levels, glcm_levels, offs)
        del levels
    with timed("region choice"):
        choice = choose_regions(contrast, entropy, select)
        fused = fused_texture(stack.colours, labels, choice, feather)
    timings["total"] = sum(timings.values())
    return FusionResult(intermediate=intermediate, source_map=source_map, labels=labels, dams=dams,
                        choice=choice, contrast=contrast, entropy=entropy, fused=fused,
                        timings=timings, params=params)


def check_fuse_params(mode="paper", pixel_rule="scan", seed="max", seg_method="arrows", smooth_passes=2,
                      seg_levels=20, arrow_threshold=2, dam_width=1, min_region=None, glcm_levels=256,
                      distances=(1,), angles=(0.0,), select="both", feather=0.0, allow_single=False):
    """Check every parameter of ``fuse`` before any work; return the GLCM (row, col) offsets.

    Raises TexfuseError naming the first bad parameter.
    """
    if mode not in MODES:
        raise TexfuseError(f"`mode` must be 'paper' or 'quality', got {mode!r}")
    if mode == "quality":
        raise TexfuseError("`mode='quality'` is not available yet; use mode='paper'")
    for name, value, allowed in (("pixel_rule", pixel_rule, RULES), ("seed", seed, SEEDS),
                                 ("select", select, SELECTS)):
        if value not in allowed:
            raise TexfuseError(f"`{name}` must be one of {', '.join(allowed)}, got {value!r}")
    try:
        check_params(seg_method, smooth_passes, seg_levels, arrow_threshold, dam_width, min_region)
    except TexfuseError as exc:  # name the parameter as fuse() calls it
        raise TexfuseError(str(exc).replace("`method`", "`seg_method`").replace("`levels`", "`seg_levels`")) from None
    check_levels(glcm_levels, "glcm_levels")
    offs = offsets(distances, angles)
    if not np.isfinite(feather) or feather < 0:
        raise TexfuseError(f"`feather` must be >= 0, got {feather!r}")
    return offs
