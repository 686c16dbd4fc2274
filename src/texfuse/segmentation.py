"""Stage 2: watershed segmentation of the gray IF image into regions.

The paper's watershed: mean filter (eq. 1), gray-level reduction (eq. 2),
arrows from each pixel to its greater 8-neighbours, and dams where a pixel
receives more than two arrows. SPEC stage 2 fixes the reading implemented here
as ``method="arrows"``; ``method="marker"`` is scikit-image's marker-based
watershed for comparison.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._kernels import segmentation as _k
from ._threads import in_parallel, map_tasks, thread_count
from .errors import TexfuseError
from .params import SEG_METHODS as METHODS
from .pixel_fusion import PickedGray, readonly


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


def _ranges(n: int, min_chunk: int = 16) -> list[tuple[int, int]]:
    """``range(n)`` cut into chunks for the shared pool (as ``_threads.in_parallel`` cuts it)."""
    chunk = max(min_chunk, -(-n // (thread_count() * 8)))
    return [(lo, min(n, lo + chunk)) for lo in range(0, n, chunk)]


#: what ``smooth_reduce_rows`` is given for the picked gray values when it reads a plain image (not read)
_NO_PICK = (None, readonly(np.empty((0, 0, 3), dtype=np.uint8)), np.empty((0, 3, 256)),
            np.empty((0, 0), dtype=np.int32))


def _smooth(gray, passes: int, levels: int, reduced: bool = True, smoothed: bool = False):
    """The gray image smoothed ``passes`` times (eq. 1) and reduced (eq. 2), in one streaming pass.

    ``gray`` is an (H, W) array or a ``pixel_fusion.PickedGray`` (the IF
    image's gray, made from its colours as it is read). Returns (q (H, W) uint8 or
    None, smoothed (H, W) float64 or None, the number of non-finite gray values).
    """
    if isinstance(gray, PickedGray):
        plain, pick = None, gray.kernel_args()
    else:
        plain, pick = np.ascontiguousarray(gray, dtype=np.float64), _NO_PICK
    H, W = gray.shape
    q = np.empty((H, W), dtype=np.uint8) if reduced else None
    out = np.empty((H, W)) if smoothed else None
    bad = map_tasks(lambda b: _k.smooth_reduce_rows(b[0], b[1], plain, *pick, passes, float(levels), out, q),
                    _ranges(H))
    return q, out, int(sum(bad))


def mean_filter(gray: np.ndarray, passes: int = 2) -> np.ndarray:
    """3 x 3 mean filter (paper eq. 1) repeated ``passes`` times, borders replicated.

    Returns a new (H, W) float64 array; ``gray`` is not modified.
    """
    return _smooth(gray, passes, 20, reduced=False, smoothed=True)[1]


def reduce_levels(smoothed: np.ndarray, levels: int = 20) -> np.ndarray:
    """Gray-level reduction (paper eq. 2): ``Q = floor(levels * P / 255 + 1e-9)`` as uint8."""
    smoothed = np.ascontiguousarray(smoothed, dtype=np.float64)
    q = np.empty(smoothed.shape, dtype=np.uint8)
    in_parallel(_k.reduce_rows, q.shape[0], smoothed, float(levels), q, min_chunk=16)
    return q


def smooth_and_reduce(gray, passes: int = 2, levels: int = 20) -> np.ndarray:
    """``reduce_levels(mean_filter(gray, passes), levels)`` in one pass over the image (equal, bit for bit).

    ``gray``: an (H, W) array or a ``pixel_fusion.PickedGray``.
    """
    return _smooth(gray, passes, levels)[0]


def _dams(reduced: np.ndarray, arrow_threshold: int, dam_width: int) -> np.ndarray:
    reduced = np.ascontiguousarray(reduced, dtype=np.uint8)
    dams = np.empty(reduced.shape, dtype=np.bool_)
    in_parallel(_k.dam_rows, reduced.shape[0], reduced, int(arrow_threshold), int(dam_width), dams, min_chunk=16)
    return dams


def arrow_dams(reduced: np.ndarray, arrow_threshold: int = 2) -> np.ndarray:
    """Dam pixels: those receiving more than ``arrow_threshold`` arrows (lower 8-neighbours).

    Outside the image Q is replicated from the nearest border pixel.
    """
    return _dams(reduced, arrow_threshold, 0)


def closed_dams(reduced: np.ndarray, arrow_threshold: int = 2, dam_width: int = 1) -> np.ndarray:
    """``close_dams(arrow_dams(reduced, arrow_threshold), dam_width)`` in one pass (equal)."""
    return _dams(reduced, arrow_threshold, dam_width)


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


@dataclass
class _Runs:
    """The runs of non-dam pixels and their regions (4-connected), ``label`` made them."""

    row_start: np.ndarray  # (H + 1,) int64: row i's runs are row_start[i] .. row_start[i + 1] - 1
    run_lo: np.ndarray  # (N,) int32: first column
    run_hi: np.ndarray  # (N,) int32: one past the last column
    final: np.ndarray  # (N,) int32: region 1..n of each run
    sizes: np.ndarray  # (n + 1,) int64: pixels per region (0 for index 0, the dams)
    first_pixel: np.ndarray  # (n + 1,) int64: flat index of each region's first pixel
    n: int

    def write(self, shape, lut: np.ndarray) -> np.ndarray:
        """The (H, W) int32 map ``lut[region]``, ``lut[0]`` on the dams."""
        labels = np.empty(shape, dtype=np.int32)
        in_parallel(_k.write_labels, shape[0], self.row_start, self.run_lo, self.run_hi, self.final,
                    np.ascontiguousarray(lut, dtype=np.int32), labels, min_chunk=16)
        return labels


def _find_runs(dams: np.ndarray, bands: int | None = None) -> _Runs:
    """The 4-connected regions of the non-dam pixels, by runs and union-find in row bands.

    Each band finds its runs and joins them to the touching runs of the row
    above, at once on the pool; then the bands are joined at their borders
    and every run gets its region, numbered 1..n in raster order of the
    regions' first pixels (the root of a set is its first run), as
    ``scipy.ndimage.label(~dams)`` numbers them.
    """
    H, W = dams.shape
    if bands is None:  # four a thread, handed out as threads free up: on a shared machine a thread
        bands = 4 * thread_count()  # that waits for a core holds the others back less
    n_bands = max(1, min(bands, H))
    bands = [(H * t // n_bands, H * (t + 1) // n_bands) for t in range(n_bands)]
    counts = map_tasks(lambda b: _k.count_runs(b[0], b[1], dams), bands)
    n_runs = int(sum(counts))
    firsts = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    row_start = np.empty(H + 1, dtype=np.int64)
    run_lo = np.empty(n_runs, dtype=np.int32)
    run_hi = np.empty(n_runs, dtype=np.int32)
    map_tasks(lambda t: _k.find_runs(bands[t][0], bands[t][1], dams, firsts[t], row_start, run_lo, run_hi),
              range(len(bands)))
    parent = np.empty(n_runs, dtype=np.int64)
    map_tasks(lambda b: _k.join_band(b[0], b[1], parent, row_start, run_lo, run_hi), bands)
    for lo, _ in bands[1:]:  # the band borders, in order
        _k.join_rows(parent, row_start, run_lo, run_hi, lo)
    final = np.empty(n_runs, dtype=np.int32)
    sizes = np.zeros(n_runs + 1, dtype=np.int64)
    first_pixel = np.zeros(n_runs + 1, dtype=np.int64)
    n = int(_k.resolve_runs(parent, run_lo, run_hi, row_start, final, sizes, first_pixel, W))
    return _Runs(row_start, run_lo, run_hi, final, sizes[:n + 1], first_pixel[:n + 1], n)


def label(dams: np.ndarray) -> tuple[np.ndarray, int]:
    """The 4-connected regions of the non-dam pixels: (labels (H, W) int32, 0 on dams and 1..n, n).

    Equal to ``scipy.ndimage.label(~dams)`` (regions numbered in raster order
    of their first pixel), by runs and a banded union-find.
    """
    dams = np.ascontiguousarray(dams, dtype=np.bool_)
    runs = _find_runs(dams)
    return runs.write(dams.shape, np.arange(runs.n + 1)), runs.n


def _kept(sizes: np.ndarray, min_region: int) -> np.ndarray | None:
    """Which labels keep their pixels (index 0, the dams, never); None when no region has a pixel."""
    if sizes.size == 1 or sizes[1:].max() == 0:
        return None
    keep = sizes >= max(min_region, 1)
    keep[0] = False
    if not keep.any():
        keep[np.argmax(sizes[1:]) + 1] = True  # the largest; the lowest label on ties
    return keep


def _fill(labels: np.ndarray, first_kept: np.ndarray, n_fill: int):
    """Fill the pixels labelled -1 from their nearest kept pixel (labels 0..R-1), in place; renumber.

    ``first_kept[r]``: the flat index of region r's first pixel before the
    fill; ``n_fill``: the number of pixels to fill. Nearest is by the
    Euclidean distance transform, computed by the two-pass algorithm of
    Maurer et al. (2003) that ``scipy.ndimage.distance_transform_edt`` uses,
    with its comparisons, hence its ties (and without its (2, H, W) index
    array, nor any (H, W) map of nearest rows: on bands of rows at once,
    ``_kernels.segmentation.mark_below`` marks the pixels to fill with the
    nearest kept row below, then ``fill_rows`` streams down the band, from
    the kept rows nearest the band that the marking found in the others).
    Regions are then renumbered in raster order of their first pixel.
    Returns (labels, R).
    """
    H, W = labels.shape
    count = len(first_kept)
    first = first_kept.astype(np.int64)
    if n_fill:
        bands = _ranges(H)
        firsts = np.empty((len(bands), W), dtype=np.int64)
        lasts = np.empty((len(bands), W), dtype=np.int64)
        map_tasks(lambda t: _k.mark_below(*bands[t], labels, firsts[t], lasts[t]), range(len(bands)))
        # per band and column, the last kept row above the band (-1: none) and the first below it (H)
        above = np.maximum.accumulate(np.concatenate([np.full((1, W), -1), lasts[:-1]]), axis=0)
        below = np.minimum.accumulate(np.concatenate([firsts[1:], np.full((1, W), H)])[::-1], axis=0)[::-1]

        def fill(t):
            first_fill = np.full(count, -1, dtype=np.int64)
            _k.fill_rows(*bands[t], labels, above[t].copy(), below[t].copy(), first_fill)
            return first_fill

        for first_fill in map_tasks(fill, range(len(bands))):
            filled = first_fill >= 0
            first[filled] = np.minimum(first[filled], first_fill[filled])
    order = np.argsort(first, kind="stable")
    if np.any(order != np.arange(count)):
        new_id = np.empty(count, dtype=np.int32)
        new_id[order] = np.arange(count, dtype=np.int32)
        in_parallel(_k.map_rows, H, labels, new_id, labels, min_chunk=16)
    return labels, count


def _label_stats(labels: np.ndarray, n_labels: int):
    """(sizes, first_pixel) of labels 0..n_labels-1: pixel counts and flat index of the first pixel (H * W if none)."""
    H, W = labels.shape

    def stats(b):
        sizes = np.zeros(n_labels, dtype=np.int64)
        first = np.full(n_labels, H * W, dtype=np.int64)
        _k.label_stats(b[0], b[1], labels, sizes, first)
        return sizes, first

    n = max(1, min(thread_count(), H))  # few bands: each holds two arrays of n_labels
    parts = map_tasks(stats, [(H * t // n, H * (t + 1) // n) for t in range(n)])
    return sum(p[0] for p in parts), np.minimum.reduce([p[1] for p in parts])


def renumber(labels: np.ndarray, n_labels: int) -> tuple[np.ndarray, int]:
    """Renumber labels (0..n_labels-1) 0..R-1 in raster order of their first pixel; returns (labels, R)."""
    labels = np.ascontiguousarray(labels, dtype=np.int32)
    sizes, first = _label_stats(labels, n_labels)
    present = np.flatnonzero(sizes)
    order = present[np.argsort(first[present], kind="stable")]
    new_id = np.full(n_labels, -1, dtype=np.int32)
    new_id[order] = np.arange(len(order), dtype=np.int32)
    out = np.empty_like(labels)
    in_parallel(_k.map_rows, labels.shape[0], labels, new_id, out, min_chunk=16)
    return out, len(order)


def fill_regions(labels: np.ndarray, n_labels: int, min_region: int):
    """Give dam pixels (label 0) and pixels of regions under ``min_region`` the nearest kept region.

    ``labels`` holds 0 for dams and 1..n_labels for regions. Nearest is by the
    Euclidean distance transform (``_fill``), with the ties of
    ``scipy.ndimage.distance_transform_edt``. If no region is kept, the
    largest is; with no region at all the image is one region.
    Returns the renumbered (H, W) int32 labels and their count.
    """
    labels = np.ascontiguousarray(labels, dtype=np.int32)
    H, W = labels.shape
    sizes, first = _label_stats(labels, n_labels + 1)
    keep = _kept(sizes, min_region)
    if keep is None:
        return np.zeros(labels.shape, dtype=np.int32), 1
    lut = np.full(n_labels + 1, -1, dtype=np.int32)
    lut[keep] = np.arange(int(keep.sum()), dtype=np.int32)
    out = np.empty_like(labels)
    in_parallel(_k.map_rows, H, labels, lut, out, min_chunk=16)
    return _fill(out, first[keep], H * W - int(sizes[keep].sum()))


def _regions(dams: np.ndarray, min_region: int):
    """The regions of a closed dam mask: labelled, small ones and dams filled, renumbered."""
    runs = _find_runs(dams)
    keep = _kept(runs.sizes, min_region)
    if keep is None:
        return np.zeros(dams.shape, dtype=np.int32), 1
    lut = np.full(runs.n + 1, -1, dtype=np.int32)
    lut[keep] = np.arange(int(keep.sum()), dtype=np.int32)  # raster order of first pixel already
    labels = runs.write(dams.shape, lut)
    return _fill(labels, runs.first_pixel[keep], dams.size - int(runs.sizes[keep].sum()))


def segment(gray, method: str = "arrows", smooth_passes: int = 2, levels: int = 20,
            arrow_threshold: int = 2, dam_width: int = 1, min_region: int | None = None) -> Segmentation:
    """Watershed segmentation of a gray image into closed regions (SPEC stage 2).

    Parameters
    ----------
    gray : (H, W) float or pixel_fusion.PickedGray
        Gray image on the 0..255 scale (the BT.601 gray of the IF image),
        or the IF image's gray as ``pixel_fusion.fuse_inputs`` returns it
        (made from its colours by the source map as it is read, never stored).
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
    if not isinstance(gray, PickedGray):
        gray = np.asarray(gray)
        if gray.ndim != 2 or gray.size == 0:
            raise TexfuseError(f"`gray` must be a non-empty (H, W) image, got shape {gray.shape}")
        if not np.issubdtype(gray.dtype, np.number):
            raise TexfuseError("`gray` must hold finite numbers")
    check_params(method, smooth_passes, levels, arrow_threshold, dam_width, min_region)
    H, W = gray.shape
    min_region = max(16, H * W // 10000) if min_region is None else int(min_region)

    if method == "arrows":
        reduced, _, bad = _smooth(gray, smooth_passes, levels)  # the finiteness check, folded in
        if bad:
            raise TexfuseError("`gray` must hold finite numbers")
        dams = closed_dams(reduced, arrow_threshold, dam_width)
        labels, count = _regions(dams, min_region)
    else:
        gray = gray.array() if isinstance(gray, PickedGray) else gray
        if not np.all(np.isfinite(gray)):
            raise TexfuseError("`gray` must hold finite numbers")
        smoothed = mean_filter(gray, smooth_passes)
        reduced = reduce_levels(smoothed, levels)
        raw, n, dams = _marker_watershed(smoothed)
        del smoothed
        labels, count = fill_regions(raw, int(n), min_region)
    return Segmentation(labels=labels, dams=dams, count=count, reduced=reduced)


def _marker_watershed(smoothed):
    """scikit-image's marker-based watershed on the Sobel gradient; returns (labels, n, dams).

    Labels are 1..n; region boundaries are the dams (label 0 is never used).
    """
    from scipy import ndimage as ndi  # only here: the default path does not import it (0.1-0.4 s)
    from skimage.filters import sobel
    from skimage.segmentation import find_boundaries, watershed

    gradient = sobel(smoothed)
    markers, n = ndi.label(gradient <= np.quantile(gradient, 0.2))
    if n == 0:
        markers[:] = 1
    labels = watershed(gradient, markers)
    dams = find_boundaries(labels, connectivity=1, mode="inner")
    return labels.astype(np.int32), int(labels.max()), dams
