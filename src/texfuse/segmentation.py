"""Stage 2: watershed segmentation of the gray IF image into regions.

The paper's watershed: mean filter (eq. 1), gray-level reduction (eq. 2),
arrows from each pixel to its greater 8-neighbours, and dams where a pixel
receives more than two arrows. SPEC stage 2 fixes the reading implemented here
as ``method="arrows"``; ``method="marker"`` is scikit-image's marker-based
watershed for comparison.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
from scipy import ndimage as ndi

from ._kernels import segmentation as _k
from .errors import TexfuseError
from .params import SEG_METHODS as METHODS


@dataclass
class Segmentation:
    """Regions of an image.

    Attributes
    ----------
    labels : (H, W) int32
        Region of every pixel, 0..count-1, numbered in raster order of each
        region's first pixel.
    dams : (H, W) bool
        The closed (dilated) dam mask used for labelling: the watershed lines.
    count : int
        Number of regions R.
    reduced : (H, W) uint8
        The smoothed, gray-level-reduced image Q (paper Fig. 3e).
    """

    labels: np.ndarray
    dams: np.ndarray
    count: int
    reduced: np.ndarray


def check_params(method="arrows", smooth_passes=2, levels=20, arrow_threshold=2, dam_width=1, min_region=None):
    """Raise TexfuseError naming the first bad parameter of ``segment`` (ranges: ``params.FusionParams``)."""
    from .params import FusionParams, check_value

    for field, value, name in (("seg_method", method, "method"), ("smooth_passes", smooth_passes, None),
                               ("seg_levels", levels, "levels"), ("arrow_threshold", arrow_threshold, None),
                               ("dam_width", dam_width, None), ("min_region", min_region, None)):
        check_value(FusionParams, field, value, name)


def mean_filter(gray: np.ndarray, passes: int = 2) -> np.ndarray:
    """3 x 3 mean filter (paper eq. 1) repeated ``passes`` times, borders replicated.

    Returns a new (H, W) float64 array; ``gray`` is not modified.
    """
    src = np.ascontiguousarray(gray, dtype=np.float64)
    if passes == 0:
        return src.copy()
    out = np.empty_like(src)
    _k.mean3x3(src, out)
    tmp = np.empty_like(out) if passes > 1 else None
    for _ in range(passes - 1):
        _k.mean3x3(out, tmp)
        out, tmp = tmp, out
    return out


def reduce_levels(smoothed: np.ndarray, levels: int = 20) -> np.ndarray:
    """Gray-level reduction (paper eq. 2): ``Q = floor(levels * P / 255 + 1e-9)`` as uint8."""
    q = np.empty(smoothed.shape, dtype=np.uint8)
    _k.reduce_levels(np.ascontiguousarray(smoothed, dtype=np.float64), float(levels), q)
    return q


def smooth_and_reduce(gray: np.ndarray, passes: int = 2, levels: int = 20) -> np.ndarray:
    """``reduce_levels(mean_filter(gray, passes), levels)`` in one pass over the image (equal, bit for bit)."""
    q = np.empty(gray.shape, dtype=np.uint8)
    _k.smooth_reduce(np.ascontiguousarray(gray, dtype=np.float64), passes, float(levels), 32, q)
    return q


def arrow_dams(reduced: np.ndarray, arrow_threshold: int = 2) -> np.ndarray:
    """Dam pixels: those receiving more than ``arrow_threshold`` arrows (lower 8-neighbours).

    Outside the image Q is replicated from the nearest border pixel.
    """
    dams = np.empty(reduced.shape, dtype=np.bool_)
    _k.dam_pixels(np.ascontiguousarray(reduced), arrow_threshold, dams)
    return dams


def close_dams(dams: np.ndarray, dam_width: int = 1) -> np.ndarray:
    """Dilate the dam mask by a 3 x 3 square ``dam_width`` times (outside the image is not a dam).

    Each 3 x 3 dilation is two separable passes of shifted ORs over the whole
    mask, which NumPy runs as vector code.
    """
    out = np.array(dams, dtype=np.bool_)
    for _ in range(dam_width):
        rows = out.copy()
        rows[:, 1:] |= out[:, :-1]
        rows[:, :-1] |= out[:, 1:]
        out = rows.copy()
        out[1:] |= rows[:-1]
        out[:-1] |= rows[1:]
    return out


def renumber(labels: np.ndarray, n_labels: int) -> tuple[np.ndarray, int]:
    """Renumber labels 0..R-1 in raster order of their first pixel."""
    new_id = np.empty(n_labels, dtype=np.int32)
    count = _k.first_seen_order(labels, n_labels, new_id)
    out = np.empty(labels.shape, dtype=np.int32)
    _k.relabel(labels, new_id, out)
    return out, int(count)


def fill_regions(labels: np.ndarray, n_labels: int, min_region: int):
    """Give dam pixels (label 0) and pixels of regions under ``min_region`` the nearest kept region.

    ``labels`` holds 0 for dams and 1..n_labels for regions. Nearest is by the
    Euclidean distance transform, computed by the two-pass algorithm of
    Maurer et al. (2003) that ``scipy.ndimage.distance_transform_edt`` uses,
    with its comparisons, hence its ties (and without its (2, H, W) index
    array). If no region is kept, the largest is; with no region at all the
    image is one region.
    Returns the renumbered (H, W) int32 labels and their count.
    """
    threads = numba.get_num_threads()
    sizes = np.empty(n_labels + 1, dtype=np.int64)
    _k.label_sizes(labels, threads, sizes)
    sizes[0] = 0  # dams are never a region
    keep = sizes >= max(min_region, 1)
    if not keep.any():
        if n_labels == 0:
            return np.zeros(labels.shape, dtype=np.int32), 1
        keep[np.argmax(sizes)] = True
    kept = np.empty(labels.shape, dtype=np.bool_)
    if _k.kept_mask(labels, keep, kept):
        feat = np.empty(labels.shape, dtype=np.int32)
        filled = np.empty(labels.shape, dtype=np.int32)
        _k.nearest_kept_rows(kept, 4 * threads, feat)
        _k.fill_from_nearest(labels, kept, feat, filled)
        labels = filled
        del feat
    return renumber(labels, n_labels + 1)


def segment(gray, method: str = "arrows", smooth_passes: int = 2, levels: int = 20,
            arrow_threshold: int = 2, dam_width: int = 1, min_region: int | None = None) -> Segmentation:
    """Watershed segmentation of a gray image into closed regions (SPEC stage 2).

    Parameters
    ----------
    gray : (H, W) float
        Gray image on the 0..255 scale (the BT.601 gray of the IF image).
    method : {"arrows", "marker"}
        ``arrows``: the paper's watershed. The image is smoothed by the 3 x 3
        mean filter (eq. 1) ``smooth_passes`` times, reduced to
        ``levels + 1`` gray levels (eq. 2), and every pixel receiving more
        than ``arrow_threshold`` arrows (that is, with more than that many
        lower 8-neighbours) is a dam pixel. The dam mask is dilated
        ``dam_width`` times by a 3 x 3 square so that regions are closed;
        regions are the 4-connected components of the other pixels.
        ``marker``: scikit-image's watershed on the Sobel gradient of the
        smoothed image, with markers at the connected low-gradient areas (the
        lowest fifth of gradient values); its dams are the region boundaries.
    smooth_passes, levels, arrow_threshold, dam_width : int
        As above; ``levels`` in 1..255.
    min_region : int or None
        Regions smaller than this many pixels, and the dam pixels, take the
        label of the nearest remaining region pixel. None means
        ``max(16, H * W // 10000)``; 0 keeps every region.

    Returns
    -------
    Segmentation
        ``.labels`` (H, W) int32 with every pixel labelled 0..R-1 in raster
        order of first pixel, ``.dams`` (H, W) bool, ``.count`` R and
        ``.reduced`` (H, W) uint8.

    References
    ----------
    Al-Asadi and Baqer, "A Novel Fusion Method in Texture Mapping
    Environment", eq. 1-2 and Fig. 3-5.

    Examples
    --------
    >>> import numpy as np
    >>> img = np.zeros((20, 20)); img[:, 10:] = 255
    >>> segment(img, min_region=0).count
    2
    """
    gray = np.asarray(gray)
    if gray.ndim != 2 or gray.size == 0:
        raise TexfuseError(f"`gray` must be a non-empty (H, W) image, got shape {gray.shape}")
    if not np.issubdtype(gray.dtype, np.number) or not np.all(np.isfinite(gray)):
        raise TexfuseError("`gray` must hold finite numbers")
    check_params(method, smooth_passes, levels, arrow_threshold, dam_width, min_region)
    H, W = gray.shape
    min_region = max(16, H * W // 10000) if min_region is None else int(min_region)

    if method == "arrows":
        reduced = smooth_and_reduce(gray, smooth_passes, levels)
        dams = close_dams(arrow_dams(reduced, arrow_threshold), dam_width)
        raw, n = ndi.label(~dams)  # 4-connected: scipy's default cross
    else:
        smoothed = mean_filter(gray, smooth_passes)
        reduced = reduce_levels(smoothed, levels)
        raw, n, dams = _marker_watershed(smoothed)
        del smoothed
    labels, count = fill_regions(raw.astype(np.int32, copy=False), int(n), min_region)
    return Segmentation(labels=labels, dams=dams, count=count, reduced=reduced)


def _marker_watershed(smoothed):
    """scikit-image's marker-based watershed on the Sobel gradient; returns (labels, n, dams).

    Labels are 1..n; region boundaries are the dams (label 0 is never used).
    """
    from skimage.filters import sobel
    from skimage.segmentation import find_boundaries, watershed

    gradient = sobel(smoothed)
    markers, n = ndi.label(gradient <= np.quantile(gradient, 0.2))
    if n == 0:
        markers[:] = 1
    labels = watershed(gradient, markers)
    dams = find_boundaries(labels, connectivity=1, mode="inner")
    return labels.astype(np.int32), int(labels.max()), dams
