"""``fuse()``: the image side of the pipeline, SPEC stages 1-4 in order, with timings."""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np

from .errors import TexfuseError
from .glcm import RegionIndex, offsets, quantise_gray
from .images import load_images
from .params import MAX_PIXELS, FusionParams
from .pixel_fusion import Stack, fuse_inputs, prepare
from .progress import ensure
from .progress import timed as timed_stage
from .region_fusion import choose_regions, fused_texture
from .segmentation import segment


@dataclass(eq=False)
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
    transforms : (K, 3, 3) float64
        ``transforms[k]`` maps a pixel (x, y, 1) of the reference frame
        (input 0) to the point of input k that was sampled for it (SPEC
        section 12); all the identity without ``align``.
    registration : dict or None
        With ``align``: the model, the transforms and each registration's
        residual, correlation, iterations and convergence (``texfuse.align``).
    quality : dict or None
        With ``mode="quality"``: what the mode estimated (the blur scale
        ``sigma``, the decision threshold ``tau``, the ``noise`` level).
    timings : dict[str, float]
        Seconds per stage.
    params : dict
        The parameters ``fuse`` was called with (``FusionParams.asdict()``).
    """

    intermediate: np.ndarray
    source_map: np.ndarray
    labels: np.ndarray
    dams: np.ndarray
    choice: np.ndarray
    contrast: np.ndarray
    entropy: np.ndarray
    fused: np.ndarray
    transforms: np.ndarray | None = None
    registration: dict | None = None
    quality: dict | None = None
    timings: dict = field(default_factory=dict)
    params: dict = field(default_factory=dict)

    @property
    def count(self) -> int:
        """Number of regions R."""
        return int(self.choice.shape[0])


def fuse(images, mode: str = "paper", *, align: str | None = None, pixel_rule: str = "scan", seed: str = "max",
         seg_method: str = "arrows", smooth_passes: int = 2, seg_levels: int = 20,
         arrow_threshold: int = 2, dam_width: int = 1, min_region: int | None = None,
         glcm_levels: int = 256, distances=(1,), angles=(0.0,), select: str = "both",
         feather: float = 0.0, confidence: float = 32.0, blur_sigma: float | None = None, resize: bool = False,
         allow_single: bool = False, max_pixels: int = MAX_PIXELS, names=None, progress=None) -> FusionResult:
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
    mode : {"paper", "quality"}
        ``"paper"`` is the method above. ``"quality"`` (``texfuse.quality``)
        decides pixel by pixel which input is in focus (each input against a
        re-blurred composite), then splits the watershed regions by that
        decision; every field of the result keeps its meaning (SPEC 12).
    confidence, blur_sigma : the quality mode's own (``texfuse.quality``).
    align : None or {"translation", "similarity", "affine", "homography"}
        Register inputs 1.. to input 0 before fusing (SPEC section 12).
    pixel_rule, seed : see ``variance_fuse`` (``rule``, ``seed``).
    seg_method, smooth_passes, seg_levels, arrow_threshold, dam_width, min_region :
        see ``segment`` (``method``, ..., ``levels``, ...).
    glcm_levels, distances, angles : see ``glcm_features``.
    select : {"both", "contrast", "entropy"}
        Score of stage 4, see ``region_fusion.choose_regions``.
    feather : float
        0 (default) pastes regions as they are; > 0 blends across region
        borders with a Gaussian of that sigma (pixels), at most 256.
    resize : bool
        Resize every image to the size of the first instead of refusing
        images of different sizes.
    allow_single : bool
        Accept one image (it then passes through unchanged).
    max_pixels : int
        Refuse images with more pixels than this (checked from a file's
        header before it is decoded).
    names : sequence of str, optional
        The inputs' names for messages (default: their paths, when paths are given).
    progress : optional
        A progress object (``texfuse.progress``); one stage per step.

    The ranges of every parameter are declared in ``texfuse.params.FusionParams``.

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
    p = FusionParams(mode=mode, align=align, pixel_rule=pixel_rule, seed=seed, seg_method=seg_method,
                     smooth_passes=smooth_passes, seg_levels=seg_levels, arrow_threshold=arrow_threshold,
                     dam_width=dam_width, min_region=min_region, glcm_levels=glcm_levels, distances=distances,
                     angles=angles, select=select, feather=feather, confidence=confidence, blur_sigma=blur_sigma,
                     resize=resize, allow_single=allow_single, max_pixels=max_pixels)
    offs = check_fuse_params(p)
    progress = ensure(progress)
    timings = {}
    timed = functools.partial(timed_stage, progress, timings)
    images = images if isinstance(images, np.ndarray) else list(images)
    if names is None and _are_paths(images):
        names = [str(im) for im in images]
    with timed("prepare"):
        stack = prepare(read_inputs(images, p), allow_single=p.allow_single)  # 8-bit RGB inputs not copied
    registration, valid = None, None
    if p.align is not None:
        with timed("align"):
            registration, gray, colour, valid = align_stack(stack.gray(), stack.colour(), p.align, names, progress)
            stack = Stack(colour, values=gray)
    stages = paper_stages if p.mode == "paper" else quality_stages
    out = stages(stack, valid, p, offs, timed)
    timings["total"] = sum(timings.values())
    K = stack.shape[0]
    transforms = np.repeat(np.eye(3)[None], K, axis=0) if registration is None else registration.transforms
    return FusionResult(**out, transforms=transforms, registration=_registration_summary(registration),
                        timings=timings, params=p.asdict())


def paper_stages(stack: Stack, valid, p: FusionParams, offs, timed) -> dict:
    """SPEC stages 1-4, the paper's method: the FusionResult's arrays.

    stack : the inputs (``pixel_fusion.Stack``: for 8-bit inputs no float64
    gray stack, the gray values are read from the colours where a stage needs
    them); valid : (K, H, W) bool or None (after alignment); ``offs`` the GLCM
    offsets; ``timed(name)`` records each stage's time.
    """
    with timed("pixel fusion"):
        # after alignment an input competes only where it covers the reference frame
        intermediate, source_map, if_gray = fuse_inputs(stack, p.pixel_rule, p.seed, valid=valid)
    with timed("segmentation"):  # the IF gray is read from the stack by the source map, never stored
        seg = segment(if_gray, method=p.seg_method, smooth_passes=p.smooth_passes, levels=p.seg_levels,
                      arrow_threshold=p.arrow_threshold, dam_width=p.dam_width, min_region=p.min_region)
        labels, count, dams = seg.labels, seg.count, seg.dams
        del if_gray, seg  # the reduced image is not kept
        if valid is not None:  # a region that an input covers only in part becomes two
            labels, count = split_by_coverage(labels, count, valid)
    with timed("glcm"):
        levels = quantise_gray(stack, p.glcm_levels)  # from the inputs' colours for 8-bit inputs
        contrast, entropy = RegionIndex(labels).features(levels, p.glcm_levels, offs)
        del levels
    with timed("region choice"):
        eligible = None if valid is None else covering_inputs(valid, labels, count)
        choice = choose_regions(contrast, entropy, p.select, eligible)
        fused = fused_texture(stack.colours, labels, choice, p.feather)
    return dict(intermediate=intermediate, source_map=source_map, labels=labels, dams=dams, choice=choice,
                contrast=contrast, entropy=entropy, fused=fused)


def quality_stages(stack: Stack, valid, p: FusionParams, offs, timed) -> dict:
    """``mode="quality"``: a focus decision, split watershed regions (``texfuse.quality``); the same arrays."""
    from .quality import fuse_quality

    return fuse_quality(stack.gray(), stack.colour(), valid, options=p.kwargs(), timed=timed)


def _are_paths(images) -> bool:
    return (not isinstance(images, np.ndarray) and len(images) > 0
            and all(isinstance(im, (str, bytes)) or hasattr(im, "__fspath__") for im in images))


def align_stack(gray, colour, model, names=None, progress=None):
    """Register inputs 1.. to input 0 and resample them into its frame (``texfuse.align``).

    Returns (registration, gray, colour, valid): the stacks in the reference
    frame, and ``valid`` (K, H, W) bool, False where a reference pixel falls
    outside input k. There input k holds input 0's own values, so the scan
    (which breaks ties towards the lowest input) never takes it, and
    ``covering_inputs`` keeps it out of the regions it does not cover.
    """
    from .align import register, warp

    registration = register(gray, model, names=names, progress=progress)
    gray, colour, valid = warp(gray, colour, registration.transforms)
    return registration, gray, colour, valid


def split_by_coverage(labels, count, valid):
    """Split every region where the set of inputs covering its pixels changes.

    Each part of a region is then covered wholly, or not at all, by each
    input, so an input competes for exactly the regions it covers. Labels are
    renumbered 0..R'-1 in raster order of each region's first pixel.
    Returns (labels (H, W) int32, R').
    """
    from .segmentation import renumber

    partial = ~valid.all(axis=0)
    if not partial.any():
        return labels, count
    labels = labels.copy()
    signature = np.zeros(int(partial.sum()), dtype=np.int64)
    for k in range(valid.shape[0]):  # which inputs cover each partly covered pixel, as bits
        signature |= valid[k][partial].astype(np.int64) << np.int64(k % 63)
    _, new = np.unique(np.stack([labels[partial].astype(np.int64), signature]), axis=1, return_inverse=True)
    labels[partial] = count + new.ravel().astype(np.int32)
    return renumber(labels, count + int(new.max()) + 1)


def covering_inputs(valid, labels, count) -> np.ndarray:
    """(K, R) bool: input k covers every pixel of region r (input 0 always does)."""
    area = np.bincount(labels.ravel(), minlength=count)
    covered = np.stack([np.bincount(labels.ravel(), weights=v.ravel(), minlength=count) for v in valid])
    eligible = covered >= area[None, :]
    eligible[0] = True
    return eligible


def _registration_summary(registration) -> dict | None:
    """What report.json records of a registration (None without alignment)."""
    if registration is None:
        return None
    return {"model": registration.model, "reference": int(registration.reference),
            "transforms": np.asarray(registration.transforms).tolist(),
            "residuals": np.asarray(registration.residuals).tolist(),
            "correlation": np.asarray(registration.correlation).tolist(),
            "iterations": np.asarray(registration.iterations).tolist(),
            "converged": np.asarray(registration.converged).tolist()}


def read_inputs(images, params: FusionParams) -> list:
    """The images of ``fuse``: read (``load_images``) when they are paths, resized when asked."""
    from .images import resize_all

    if _are_paths(images):
        return load_images(images, resize=params.resize, allow_single=params.allow_single,
                           max_pixels=params.max_pixels)
    return resize_all(images) if params.resize else images


def check_fuse_params(params) -> list[tuple[int, int]]:
    """Check ``FusionParams`` (or a dict of ``fuse``'s keyword arguments) before any work.

    Returns the GLCM (row, col) offsets. Raises TexfuseError naming the first
    bad parameter, or a mode or alignment this version cannot run.
    """
    params = FusionParams.coerce(params, "fusion")
    return offsets(params.distances, params.angles)
