"""Stage 3: GLCM contrast (paper eq. 3) and entropy (eq. 4) of every region.

Each region's co-occurrence matrix counts only the pixel pairs that lie wholly
inside the region (SPEC stage 3). The work is linear in the pixel count: the
regions' row runs are found once, and one L x L count matrix per worker is
reused, so no R x L x L array is ever made.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._kernels import glcm as _k
from ._threads import in_parallel, map_tasks, thread_count
from .errors import TexfuseError
from .pixel_fusion import Stack, readonly


@dataclass
class GLCMFeatures:
    """GLCM features of R regions.

    Attributes
    ----------
    contrast : (R,) float64
        ``sum (i - j)^2 P(i, j)`` (paper eq. 3), averaged over the offsets.
    entropy : (R,) float64
        ``-sum P ln P`` over the non-zero entries (paper eq. 4 with the usual
        minus sign, natural log), averaged over the offsets.
    """

    contrast: np.ndarray
    entropy: np.ndarray


def offsets(distances=(1,), angles=(0.0,)) -> list[tuple[int, int]]:
    """(row, column) offsets of scikit-image's ``graycomatrix`` for each distance and angle.

    ``row = round(sin(angle) * distance)``, ``col = round(cos(angle) * distance)``,
    the pixel pair being (r, c) and (r + row, c + col); angle 0 is the right
    neighbour.
    """
    distances = np.atleast_1d(np.asarray(distances, dtype=np.float64))
    angles = np.atleast_1d(np.asarray(angles, dtype=np.float64))
    if distances.size == 0 or angles.size == 0:
        raise TexfuseError("`distances` and `angles` must each hold at least one value")
    if not (np.all(np.isfinite(distances)) and np.all(np.isfinite(angles))) or np.any(distances < 0):
        raise TexfuseError("`distances` must be finite and >= 0, `angles` finite")
    # C's round() (half away from zero), as scikit-image's kernel uses
    rnd = lambda x: int(math.copysign(math.floor(abs(x) + 0.5), x))  # noqa: E731
    return [(rnd(math.sin(a) * d), rnd(math.cos(a) * d)) for d in distances for a in angles]


class RegionIndex:
    """The row runs of each region, found once and reused for every input and offset.

    Attributes
    ----------
    labels : (H, W) int32
    count : int
        R, the number of regions (labels 0..R-1).
    starts : (R + 1,) int64
        Region r's runs are ``starts[r]`` .. ``starts[r + 1] - 1``, in raster order.
    run_row, run_lo, run_hi : (N,) int32
        Run t covers columns ``run_lo[t]`` .. ``run_hi[t] - 1`` of row ``run_row[t]``.
    """

    def __init__(self, labels: np.ndarray):
        labels = np.asarray(labels)
        if labels.ndim != 2 or not np.issubdtype(labels.dtype, np.integer):
            raise TexfuseError(f"`labels` must be an (H, W) integer array, got {labels.dtype} shape {labels.shape}")
        self.labels = np.ascontiguousarray(labels, dtype=np.int32)
        H = self.labels.shape[0]
        bands = _ranges(H)
        self.count = 0
        if labels.size:
            def label_range(b):
                out = np.empty(2, dtype=np.int64)
                _k.label_range(b[0], b[1], self.labels, out)
                return out

            ranges = np.array(map_tasks(label_range, bands))
            smallest = ranges[:, 0].min() if labels.dtype == np.int32 else labels.min()  # before any cast
            if smallest < 0:
                raise TexfuseError("`labels` must be >= 0")
            self.count = int(ranges[:, 1].max()) + 1

        def count(b):
            c = np.zeros((2, self.count), dtype=np.int64)
            _k.count_row_runs(b[0], b[1], self.labels, c[0], c[1])
            return c

        counted = np.array(map_tasks(count, bands)).reshape(len(bands), 2, self.count)
        counts = counted[:, 0]
        self.area = counted[:, 1].sum(axis=0)
        per_region = counts.sum(axis=0)
        self.starts = np.zeros(self.count + 1, dtype=np.int64)
        np.cumsum(per_region, out=self.starts[1:])
        n_runs = int(self.starts[-1])
        self.run_row = np.empty(n_runs, dtype=np.int32)
        self.run_lo = np.empty(n_runs, dtype=np.int32)
        self.run_hi = np.empty(n_runs, dtype=np.int32)
        # each band places its runs after those of the bands above: raster order within a region
        fills = self.starts[:-1] + np.cumsum(counts, axis=0) - counts
        map_tasks(lambda t: _k.fill_row_runs(bands[t][0], bands[t][1], self.labels, fills[t].copy(),
                                             self.run_row, self.run_lo, self.run_hi), range(len(bands)))

    def features(self, g: np.ndarray, levels: int, offs) -> tuple[np.ndarray, np.ndarray]:
        """Contrast and entropy, (K, R) float64 each, of the (H, W, K) gray levels ``g``, averaged over ``offs``."""
        g = np.ascontiguousarray(g, dtype=np.uint8)
        K = g.shape[2]
        contrast = np.zeros((K, self.count), dtype=np.float64)
        entropy = np.zeros((K, self.count), dtype=np.float64)
        c = np.empty((K, self.count), dtype=np.float64)
        e = np.empty((K, self.count), dtype=np.float64)
        # regions dealt by decreasing area to tasks of about equal work, handed out as threads free up
        n_tasks = max(1, min(self.count, 4 * thread_count()))
        order = np.argsort(-self.area, kind="stable")
        tasks = [np.ascontiguousarray(order[t::n_tasks]) for t in range(n_tasks)]
        for dr, dc in offs:
            offset = None if (dr, dc) == (0, 1) else (int(dr), int(dc))  # None: the right neighbour's own code
            map_tasks(lambda regions: _k.region_features(regions, g, self.labels, self.starts, self.run_row,
                                                         self.run_lo, self.run_hi, offset, levels, c, e), tasks)
            contrast += c
            entropy += e
        contrast /= len(offs)
        entropy /= len(offs)
        return contrast, entropy


def _ranges(n: int, min_chunk: int = 16) -> list[tuple[int, int]]:
    """``range(n)`` cut into chunks for the shared pool (as ``_threads.in_parallel`` cuts it)."""
    chunk = max(min_chunk, -(-n // (thread_count() * 8)))
    return [(lo, min(n, lo + chunk)) for lo in range(0, n, chunk)]


def quantise(gray_u8: np.ndarray, levels: int) -> np.ndarray:
    """``g = floor(G * levels / 256)`` of an 8-bit gray image (levels <= 256), as uint8."""
    g = np.asarray(gray_u8)
    if levels == 256:
        return np.ascontiguousarray(g, dtype=np.uint8)
    return (g.astype(np.int64) * levels // 256).astype(np.uint8)


def quantise_gray(gray, levels: int) -> np.ndarray:
    """The GLCM levels of K float gray images in one pass, interleaved for ``RegionIndex.features``.

    gray : (K, H, W) float, or a ``pixel_fusion.Stack`` (8-bit inputs: the gray
    values are computed from the inputs' colours, never stored). Returns
    (H, W, K) uint8 with ``out[..., k] = quantise(images.gray_u8(gray[k]), levels)``,
    that is ``floor(clip(rint(gray), 0, 255) * levels / 256)``.
    """
    if isinstance(gray, Stack):
        args = gray.kernel_args()
    else:
        gray = np.ascontiguousarray(gray, dtype=np.float64)
        args = (gray, _NO_COLOUR * gray.shape[0], np.zeros((gray.shape[0], 3, 256)))
    K, H, W = gray.shape
    out = np.empty((H, W, K), dtype=np.uint8)
    in_parallel(_k.level_rows, H, *args, int(levels), out, min_chunk=8)
    return out


_NO_COLOUR = (readonly(np.empty((0, 0, 3), dtype=np.uint8)),)


def _check(gray_u8, labels, levels):
    gray_u8 = np.asarray(gray_u8)
    labels = np.asarray(labels)
    if gray_u8.dtype != np.uint8 or gray_u8.ndim != 2:
        raise TexfuseError(f"`gray_u8` must be an (H, W) uint8 image, got {gray_u8.dtype} shape {gray_u8.shape}")
    if labels.shape != gray_u8.shape:
        raise TexfuseError(f"`labels` (shape {labels.shape}) must have same shape as `gray_u8` (shape {gray_u8.shape})")
    check_levels(levels)
    return gray_u8, labels


def check_levels(levels, name="levels") -> int:
    """``levels`` as an int, or a TexfuseError unless it is an integer in 2..256 (``FusionParams.glcm_levels``)."""
    from .params import FusionParams, check_value

    return check_value(FusionParams, "glcm_levels", levels, name)


def glcm_features(gray_u8, labels, levels: int = 256, distances=(1,), angles=(0.0,)) -> GLCMFeatures:
    """GLCM contrast and entropy of every region of one image.

    Parameters
    ----------
    gray_u8 : (H, W) uint8
        8-bit gray image; it is quantised to ``levels`` levels,
        ``g = floor(G * levels / 256)``.
    labels : (H, W) int
        Region of every pixel, 0..R-1.
    levels : int
        Gray levels of the matrix, 2..256.
    distances : sequence of float
        Pixel pair distances.
    angles : sequence of float
        Pixel pair angles in radians, as in scikit-image (0 is the right
        neighbour). Features are averaged over every (distance, angle).

    Returns
    -------
    GLCMFeatures
        ``.contrast`` and ``.entropy``, (R,) float64. For region r the matrix
        counts the pairs (p, p + offset) with both pixels in r, is not made
        symmetric and is normalised; a region with no pair gets 0 and 0. The
        values equal scikit-image's ``graycomatrix(symmetric=False,
        normed=True)`` + ``graycoprops`` on the region alone.

    References
    ----------
    Al-Asadi and Baqer, eq. 3-4; Haralick, Shanmugam and Dinstein (1973).

    Examples
    --------
    >>> import numpy as np
    >>> g = np.array([[0, 1], [1, 0]], np.uint8)
    >>> f = glcm_features(g, np.zeros((2, 2), int)); f.contrast.tolist(), round(float(f.entropy[0]), 4)
    ([1.0], 0.6931)
    """
    gray_u8, labels = _check(gray_u8, labels, levels)
    offs = offsets(distances, angles)
    contrast, entropy = RegionIndex(labels).features(quantise(gray_u8, levels)[:, :, None], levels, offs)
    return GLCMFeatures(contrast=contrast[0], entropy=entropy[0])
