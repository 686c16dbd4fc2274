"""Stage 1: pixel-level "variance" fusion -> the intermediate fused (IF) image.

The paper: "select the maximum (or minimum) gray level value from input images
and then take values from input images that make variance of each pixel with
its neighbouring pixel less until the last pixel in image". SPEC stage 1 fixes
the reading implemented here as ``rule="scan"``.
"""

from __future__ import annotations

import numpy as np

from ._kernels import pixel_fusion as _k
from ._threads import in_parallel, map_tasks, thread_count
from .errors import TexfuseError
from .images import LUMA, as_image, check_count, to_gray, to_rgb8
from .params import PIXEL_RULES as RULES, SEEDS, FusionParams, check_value


class Stack:
    """The K checked inputs as the stages read them: their colours and their gray images.

    Attributes
    ----------
    colours : tuple of K (H, W, 3) uint8 C-contiguous arrays
        An 8-bit RGB input is used as it is (it is never written to, and not
        copied into a stack); gray inputs are replicated to three channels,
        16-bit ones divided by 257 and rounded.
    values : (K, H, W) float64 or None
        The BT.601 gray images (SPEC 0), stored only when an input is 16-bit.
        For 8-bit inputs they are not stored: the kernels compute each value
        where they need it from ``colours`` and ``tables``, equal bit for bit
        to ``images.to_gray`` (the same products and sums, in the same order).
    tables : (K, 3, 256) float64
        ``tables[k, c, v] = w_c * v`` with the BT.601 weights (1, 0, 0 for a
        gray input): gray = (tables[k, 0, R] + tables[k, 1, G]) + tables[k, 2, B].
    """

    def __init__(self, colours, values=None, tables=None):
        # read-only views (a (K, H, W, 3) stack gives K): the kernels only read them, and one
        # array type for all K (an image from a file is read-only already) keeps K in the type
        self.colours = tuple(readonly(c) for c in colours)
        self.values = values
        K = len(self.colours)
        self.tables = np.zeros((K, 3, 256)) if tables is None else tables

    @property
    def shape(self):
        """(K, H, W)."""
        return (len(self.colours),) + self.colours[0].shape[:2]

    def kernel_args(self):
        """(values, colours, tables), as the gray-reading kernels take them."""
        return self.values, self.colours, self.tables

    def colour(self) -> np.ndarray:
        """The (K, H, W, 3) uint8 colour stack (made now)."""
        return np.stack(self.colours)

    def gray(self) -> np.ndarray:
        """The (K, H, W) float64 gray stack (made now for 8-bit inputs)."""
        if self.values is not None:
            return self.values
        out = np.empty(self.shape, dtype=np.float64)
        in_parallel(_k.gray_rows, self.shape[1], *self.kernel_args(), out, min_chunk=8)
        return out

    def picked(self, index: np.ndarray, colour: np.ndarray | None = None) -> "PickedGray":
        """The gray image taking pixel (i, j) from input ``index[i, j]`` (read on the fly).

        ``colour``: the (H, W, 3) uint8 image of those pixels' colours
        (``gather(self.colours, index)``) when the caller has it, as stage 1 does.
        """
        return PickedGray(self, index, colour)


def readonly(array: np.ndarray) -> np.ndarray:
    """A read-only C-contiguous view of ``array`` (a copy only when it is not C-contiguous)."""
    view = np.ascontiguousarray(array).view()
    view.flags.writeable = False
    return view


class PickedGray:
    """An (H, W) gray image picked pixel by pixel from a ``Stack``: the IF image's gray.

    ``stack.picked(source_map)`` equals ``np.take_along_axis(stack.gray(),
    source_map[None], 0)[0]`` without making the gray stack or the image:
    ``segmentation`` reads its rows on the fly. For 8-bit inputs each value
    is made from the picked pixel's colour (the IF image, ``colour``) by its
    input's tables, as ``Stack.gray`` makes it; for 16-bit ones it is read
    from the stored gray stack.
    """

    def __init__(self, stack: Stack, index: np.ndarray, colour: np.ndarray | None = None):
        self.stack = stack
        self.index = np.ascontiguousarray(index, dtype=np.int32)
        self.shape = self.index.shape
        if stack.values is not None:
            colour = np.empty((0, 0, 3), dtype=np.uint8)  # not read
        elif colour is None:
            colour = gather(stack.colours, self.index)
        self.colour = readonly(colour)

    def kernel_args(self):
        """(values, colour, tables, index), as ``_kernels.pixel_fusion.picked_gray_row`` takes them."""
        return self.stack.values, self.colour, self.stack.tables, self.index

    def array(self) -> np.ndarray:
        """The (H, W) float64 image."""
        out = np.empty(self.shape, dtype=np.float64)
        in_parallel(_k.picked_gray_rows, self.shape[0], *self.kernel_args(), out, min_chunk=8)
        return out


def _luma_tables(images) -> np.ndarray:
    """(K, 3, 256) float64: BT.601 weight x value for colour inputs, (1, 0, 0) x value for gray ones."""
    weights = np.array([(1.0, 0.0, 0.0) if im.ndim == 2 else LUMA for im in images])
    return weights[:, :, None] * np.arange(256.0)[None, None, :]


def prepare(images, allow_single=False) -> Stack:
    """Check the inputs and stack them (SPEC 0): a ``Stack``, gray values stored only for 16-bit inputs."""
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
    colours = map_tasks(to_rgb8, images)  # 8-bit RGB inputs as they are: no copy
    if all(im.dtype == np.uint8 for im in images):
        return Stack(colours, tables=_luma_tables(images))
    values = np.empty((K, H, W), dtype=np.float64)
    for k, im in enumerate(images):
        to_gray(im, out=values[k])
    return Stack(colours, values=values)


def _prepare(images, allow_single=False):
    """Check the inputs; return the (K, H, W) float64 gray stack and (K, H, W, 3) uint8 colour stack."""
    stack = prepare(images, allow_single)
    return stack.gray(), stack.colour()


def gather(colour, index: np.ndarray, lut: np.ndarray | None = None) -> np.ndarray:
    """Colour image taking pixel (i, j) from input ``index[i, j]``, or ``lut[index[i, j]]``.

    colour : (K, H, W, 3) uint8, or a sequence of K (H, W, 3) uint8 images
    (``Stack.colours``); index : (H, W) int; lut : (N,) int mapping index
    values to inputs (for example a region -> input choice). Returns
    (H, W, 3) uint8.
    """
    colours = tuple(readonly(np.asarray(c, dtype=np.uint8)) for c in colour)
    H, W = colours[0].shape[:2]
    out = np.empty((H, W, 3), dtype=np.uint8)
    lut = np.arange(len(colours), dtype=np.int32) if lut is None else np.ascontiguousarray(lut, dtype=np.int32)
    in_parallel(_k.gather_rows, H, colours, np.ascontiguousarray(index, dtype=np.int32), lut, out, min_chunk=8)
    return out


def _check_valid(valid, shape):
    """The (K, H, W) bool mask as the kernels take it (None stays None); input 0 always valid."""
    if valid is None:
        return None
    valid = np.asarray(valid)
    if valid.shape != tuple(shape) or valid.dtype != np.bool_:
        raise TexfuseError(f"`valid` must be a {tuple(shape)} bool array, got {valid.dtype} shape {valid.shape}")
    return np.ascontiguousarray(valid)


def _scan(stack: Stack, seed: str, valid, chunks: int | None = None, gather: bool = True):
    """The ``scan`` rule on a ``Stack``: (source (H, W) int32, intermediate (H, W, 3) uint8 or None).

    The scan is sequential, but a row depends on the rows before it only
    through the final row just above it (the rest it reads is the seed). So
    the rows are cut into ``chunks`` bands (default: one per thread, of at
    least 64 rows) scanned at once on the shared pool, each band after the
    first starting from a guess (the seed) for the row above it. Then, band
    after band, the band's first rows are scanned again from the true row
    above until a row comes out as it did from the guess; every later row
    then comes out the same too. The result is the sequential scan's, bit
    for bit; ``chunks=1`` is the plain sequential scan.
    """
    K, H, W = stack.shape
    source = np.empty((H, W), dtype=np.int32)
    intermediate = np.empty((H, W, 3), dtype=np.uint8) if gather else None
    # default: a band per thread, of at least 64 rows; an explicit count is honoured up to one row a band
    chunks = max(1, min(thread_count(), H // 64) if chunks is None else min(chunks, H))
    bounds = [H * t // chunks for t in range(chunks + 1)]
    args = (*stack.kernel_args(), valid, _negate(seed == "min"))

    def band(t, mend=False):
        return _k.scan_band(*args, bounds[t], bounds[t + 1], mend, source, intermediate)

    map_tasks(band, range(chunks))
    for t in range(1, chunks):  # mend each band's first rows from the true row above
        band(t, mend=True)
    return source, intermediate


def _negate(negate: bool):
    """The kernels' ``negate``: True, or None (numba then leaves the negating code out)."""
    return True if negate else None


def fuse_inputs(stack: Stack, rule: str = "scan", seed: str = "max", valid=None):
    """Stage 1 on a ``Stack`` (``prepare``), with no float64 gray stack for 8-bit inputs.

    valid : (K, H, W) bool, optional
        Where valid[k, i, j] is False, input k is not a candidate at (i, j):
        neither for the seed nor in the scan (for ``max`` / ``min`` it is not
        compared, for ``mean`` not averaged). Input 0 is always a candidate
        (valid[0] is not read). None: every input everywhere.

    Returns
    -------
    intermediate : (H, W, 3) uint8
    source_map : (H, W) int32
        -1 everywhere for ``mean``.
    if_gray : PickedGray or (H, W) float64
        The IF image's gray values: picked from the stack by ``source_map``,
        made from ``intermediate``'s colours (``mean``: the mean of the gray
        images, an array).
    """
    K, H, W = stack.shape
    valid = _check_valid(valid, (K, H, W))
    if rule == "mean":
        gray = stack.gray()
        colour = stack.colour()
        if valid is None:
            mean = np.rint(colour.mean(axis=0, dtype=np.float64)).astype(np.uint8)
            return mean, np.full((H, W), -1, dtype=np.int32), gray.mean(axis=0)
        used = valid.copy()
        used[0] = True
        n = used.sum(axis=0, dtype=np.float64)
        colour = np.where(used[..., None], colour, 0).sum(axis=0, dtype=np.float64) / n[..., None]
        return (np.rint(colour).astype(np.uint8), np.full((H, W), -1, dtype=np.int32),
                np.where(used, gray, 0.0).sum(axis=0) / n)
    if rule == "scan":
        source, intermediate = _scan(stack, seed, valid)
    else:
        # the seed of the scan is the max (min) rule: the first (lowest) k on ties, as argmax
        source = np.empty((H, W), dtype=np.int32)
        intermediate = np.empty((H, W, 3), dtype=np.uint8)
        in_parallel(_k.pick_rows, H, *stack.kernel_args(), valid, _negate(rule == "min"), source, intermediate,
                    min_chunk=8)
    return intermediate, source, stack.picked(source, intermediate)


def scan_gray(gray: np.ndarray, seed: str = "max", chunks: int | None = None):
    """The ``scan`` rule on a (K, H, W) float64 gray stack (see ``_scan`` for the banded threads).

    Returns
    -------
    fused_gray : (H, W) float64
    source : (H, W) int32
    """
    gray = np.ascontiguousarray(gray, dtype=np.float64)
    K, H, W = gray.shape
    stack = Stack([np.empty((H, W, 0), dtype=np.uint8)] * K, values=gray)  # no colour: nothing gathered
    source, _ = _scan(stack, seed, _check_valid(None, gray.shape), chunks, gather=False)
    return stack.picked(source).array(), source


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
    intermediate, source, _ = fuse_inputs(prepare(images), rule, seed)
    return intermediate, source


def fuse_stack(gray, colour, rule="scan", seed="max", valid=None):
    """Stage 1 on prepared stacks; also returns the IF image's gray values.

    gray : (K, H, W) float64; colour : (K, H, W, 3) uint8; valid : optional
    (K, H, W) bool, see ``fuse_inputs``.
    Returns (intermediate (H, W, 3) uint8, source_map (H, W) int32, if_gray (H, W) float64).
    """
    stack = Stack([np.ascontiguousarray(c, dtype=np.uint8) for c in colour],
                  values=np.ascontiguousarray(gray, dtype=np.float64))
    intermediate, source, if_gray = fuse_inputs(stack, rule, seed, valid)
    return intermediate, source, (if_gray.array() if isinstance(if_gray, PickedGray) else if_gray)
