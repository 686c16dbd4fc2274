"""Stage 1: pixel-level "variance" fusion -> the intermediate fused (IF) image.

The paper: "select the maximum (or minimum) gray level value from input images
and then take values from input images that make variance of each pixel with
its neighbouring pixel less until the last pixel in image". SPEC stage 1 fixes
the reading implemented here as ``rule="scan"``.
"""

from __future__ import annotations

import numpy as np

from ._kernels import pixel_fusion as _k
from .errors import TexfuseError
from .images import as_image, check_count, to_gray, to_rgb8
from .params import PIXEL_RULES as RULES, SEEDS, FusionParams, check_value


def _prepare(images, allow_single=False):
    """Check the inputs; return the (K, H, W) float64 gray stack and (K, H, W, 3) uint8 colour stack."""
    if isinstance(images, np.ndarray) and images.ndim < 3:
        raise TexfuseError(f"`images` must be a sequence of images or a (K, H, W[, 3]) stack, got shape {images.shape}")
    images = list(images)  # a (K, H, W) or (K, H, W, 3) stack is K images
    check_count(len(images), allow_single)
    images = [as_image(im, f"images[{k}]") for k, im in enumerate(images)]
    shapes = {im.shape[:2] for im in images}
    if len(shapes) > 1:
        listing = ", ".join(f"images[{k}] {im.shape[1]}x{im.shape[0]}" for k, im in enumerate(images))
        raise TexfuseError(f"images differ in size: {listing}")
    K, (H, W) = len(images), images[0].shape[:2]
    gray = np.empty((K, H, W), dtype=np.float64)
    colour = np.empty((K, H, W, 3), dtype=np.uint8)
    for k, im in enumerate(images):  # straight into the stacks: no per-image copies
        to_gray(im, out=gray[k])
        colour[k] = to_rgb8(im)
    return gray, colour


def gather(colour: np.ndarray, index: np.ndarray, lut: np.ndarray | None = None) -> np.ndarray:
    """Colour image taking pixel (i, j) from input ``index[i, j]``, or ``lut[index[i, j]]``.

    colour : (K, H, W, 3) uint8; index : (H, W) int; lut : (N,) int mapping
    index values to inputs (for example a region -> input choice). Returns
    (H, W, 3) uint8.
    """
    out = np.empty(colour.shape[1:], dtype=colour.dtype)
    lut = np.arange(colour.shape[0], dtype=np.int32) if lut is None else np.ascontiguousarray(lut, dtype=np.int32)
    _k.gather(colour, np.ascontiguousarray(index, dtype=np.int32), lut, out)
    return out


def scan_gray(gray: np.ndarray, seed: str = "max", chunks: int | None = None):
    """The ``scan`` rule on a (K, H, W) float64 gray stack.

    The scan is sequential, but a row depends on the rows before it only
    through the final row just above it (the rest it reads is the seed). So
    the rows are cut into ``chunks`` bands (default: one per numba thread,
    of at least 64 rows) scanned at once on threads, each band after the
    first starting from a guess (the seed) for the row above it. Then, band
    after band, the band's first rows are scanned again from the true row
    above until a row comes out as it did from the guess; every later row
    then comes out the same too. The result is the sequential scan's, bit
    for bit; ``chunks=1`` is the plain sequential scan.

    Returns
    -------
    fused_gray : (H, W) float64
    source : (H, W) int32
    """
    from concurrent.futures import ThreadPoolExecutor

    import numba

    gray = np.ascontiguousarray(gray, dtype=np.float64)
    K, H, W = gray.shape
    fused = np.empty((H, W), dtype=np.float64)
    source = np.empty((H, W), dtype=np.int32)
    use_max = seed == "max"
    # default: a band per thread, of at least 64 rows; an explicit count is honoured up to one row a band
    chunks = max(1, min(numba.get_num_threads(), H // 64) if chunks is None else min(chunks, H))
    bounds = [H * t // chunks for t in range(chunks + 1)]

    def guess_above(r0):
        """The seed of row r0 - 1, the guess a band starts from."""
        f = np.zeros(W)
        if r0 > 0:
            _k.seed_row(gray, 1.0 if use_max else -1.0, r0 - 1, f, np.empty(W, dtype=np.int32))
        return f

    def band(t):
        r0, r1 = bounds[t], bounds[t + 1]
        _k.scan_rows(gray, use_max, r0, r1, guess_above(r0), fused, source, False)

    if chunks == 1:
        band(0)
    else:
        with ThreadPoolExecutor(chunks) as pool:  # the kernels release the GIL
            list(pool.map(band, range(chunks)))
        for t in range(1, chunks):  # mend each band's first rows from the true row above
            r0, r1 = bounds[t], bounds[t + 1]
            _k.scan_rows(gray, use_max, r0, r1, fused[r0 - 1].copy(), fused, source, True)
    return fused, source


def variance_fuse(images, rule: str = "scan", seed: str = "max"):
    """Pixel-level fusion of K images into the intermediate fused (IF) image.

    Parameters
    ----------
    images : sequence of K >= 2 (H, W) or (H, W, 3) uint8 / uint16 arrays
        All the same height and width.
    rule : {"scan", "max", "min", "mean"}
        ``scan`` (the paper's variance fusion, SPEC stage 1): start from the
        pixel-level max (``seed="max"``) or min fusion of the BT.601 gray
        images, then visit the pixels once in raster order and set each to the
        input value G_k(p) that makes the variance of p's in-image 8-neighbours'
        current values together with G_k(p) least. Ties go to the seed rule
        (larger value for max, smaller for min), then to the lowest k.
        ``max`` / ``min``: the input with the largest / smallest gray value
        (ties: lowest k). ``mean``: the mean of the inputs' colours.
    seed : {"max", "min"}
        Seed and tie rule of ``scan``.

    Returns
    -------
    intermediate : (H, W, 3) uint8
        The IF image, each pixel's colour taken from its chosen input (gray
        inputs are replicated to 3 channels, 16-bit inputs divided by 257).
    source_map : (H, W) int32
        The input each pixel came from; for ``mean`` it is all -1.

    Examples
    --------
    >>> import numpy as np
    >>> a = np.array([[10, 200]], np.uint8); b = np.array([[100, 100]], np.uint8)
    >>> _, src = variance_fuse([a, b]); src.tolist()
    [[1, 1]]
    """
    check_value(FusionParams, "pixel_rule", rule, "rule")
    check_value(FusionParams, "seed", seed)
    gray, colour = _prepare(images)
    intermediate, source, _ = fuse_stack(gray, colour, rule, seed)
    return intermediate, source


def fuse_stack(gray, colour, rule="scan", seed="max"):
    """Stage 1 on prepared stacks; also returns the IF image's gray values.

    gray : (K, H, W) float64; colour : (K, H, W, 3) uint8.
    Returns (intermediate (H, W, 3) uint8, source_map (H, W) int32, if_gray (H, W) float64).
    """
    if rule == "mean":
        mean = np.rint(colour.mean(axis=0, dtype=np.float64)).astype(np.uint8)
        return mean, np.full(gray.shape[1:], -1, dtype=np.int32), gray.mean(axis=0)
    if rule == "scan":
        if_gray, source = scan_gray(gray, seed)
    else:
        # argmax / argmin return the first (lowest) k on ties
        source = (np.argmax(gray, axis=0) if rule == "max" else np.argmin(gray, axis=0)).astype(np.int32)
        if_gray = np.take_along_axis(gray, source[None].astype(np.intp), axis=0)[0]
    return gather(colour, source), source, if_gray
