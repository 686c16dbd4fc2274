"""Stage 0: load texture images, check them, make their gray versions.

Conventions (SPEC sections 0 and 9): images are NumPy arrays, row 0 at the
top, ``(H, W)`` gray or ``(H, W, 3)`` RGB; alpha is dropped. The gray version
is ITU-R BT.601 luma ``0.299 R + 0.587 G + 0.114 B`` in float64 on the 0..255
scale (16-bit images are divided by 257 first).
"""

from __future__ import annotations

import logging
import threading
import warnings
from pathlib import Path

import numpy as np

from .errors import TexfuseError

log = logging.getLogger("texfuse")

#: the BT.601 luma weights, in R, G, B order
LUMA = (0.299, 0.587, 0.114)


_PILLOW_LOCK = threading.Lock()


def _too_many_pixels(path, width, height, max_pixels) -> TexfuseError:
    return TexfuseError(f"image '{path}' is {width}x{height} = {width * height} pixels, more than the limit of "
                        f"{max_pixels} (raise it with max_pixels= / --max-pixels)")


def _png_is_16_bit_colour(path) -> bool:
    """True for a PNG whose header says 16 bits per sample and colour (RGB or RGBA)."""
    with open(path, "rb") as f:
        head = f.read(26)
    return head[:8] == b"\x89PNG\r\n\x1a\n" and head[12:16] == b"IHDR" and head[24] == 16 and head[25] in (2, 6)


def _read_16_bit_colour_png(path):
    """(H, W, 3) uint16 of a 16-bit RGB(A) PNG through OpenCV, or None (with a warning) without it."""
    try:
        import cv2
    except ImportError:
        log.warning("image '%s': a 16-bit colour PNG, read with 8 bits per channel "
                    "(pip install \"texfuse[png16]\" to keep 16 bits)", path)
        return None
    arr = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if arr is None or arr.dtype != np.uint16 or arr.ndim != 3:
        return None
    if arr.shape[2] == 4:
        log.info("image '%s': alpha channel dropped", path)
    return np.ascontiguousarray(arr[:, :, 2::-1])


def _float_image(arr, name) -> np.ndarray:
    """A float image in scikit-image's convention, values in [0, 1], as uint16 (``rint(v * 65535)``)."""
    if not np.all(np.isfinite(arr)):
        raise TexfuseError(f"{name} has NaN or infinite values")
    lo, hi = float(arr.min()), float(arr.max())
    if lo < 0.0 or hi > 1.0:
        raise TexfuseError(f"{name} is a float image with values {lo:g}..{hi:g}; float images must be in [0, 1] "
                           "as in scikit-image (scale it, or give uint8 / uint16 values)")
    return np.rint(arr * 65535.0).astype(np.uint16)


def _read_tiff(path) -> np.ndarray:
    """A TIFF that Pillow cannot read (float or many-channel), through tifffile (a scikit-image dependency)."""
    import tifffile

    with tifffile.TiffFile(path) as tif:
        if len(tif.pages) > 1:
            log.warning("image '%s' has %d pages; only the first is used", path, len(tif.pages))
        arr = tif.pages[0].asarray()
    if arr.ndim == 3 and arr.shape[2] > 4 and arr.shape[0] <= 4:
        arr = np.moveaxis(arr, 0, -1)  # planar (C, H, W)
    return arr


def _read_one(path, max_pixels=None) -> np.ndarray:
    """One image file as an array (as ``as_image`` returns it), its size checked from the header first."""
    from PIL import Image, UnidentifiedImageError

    from .params import MAX_PIXELS

    path = Path(path)
    max_pixels = MAX_PIXELS if max_pixels is None else int(max_pixels)
    if not path.exists():
        raise TexfuseError(f"image '{path}' does not exist")
    if path.is_dir():
        raise TexfuseError(f"image '{path}' is a folder, not an image file")
    if not path.is_file():
        raise TexfuseError(f"image '{path}' is not a regular file")
    try:
        with _PILLOW_LOCK:  # Pillow's own bomb limit is global: ours replaces it while the header is read
            saved = Image.MAX_IMAGE_PIXELS
            Image.MAX_IMAGE_PIXELS = None  # open() reads the header only; the size is checked just below
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", Image.DecompressionBombWarning)
                    im = Image.open(path)
            finally:
                Image.MAX_IMAGE_PIXELS = saved
        with im:
            width, height = im.size
            if width * height > max_pixels:
                raise _too_many_pixels(path, width, height, max_pixels)
            frames = getattr(im, "n_frames", 1)
            if frames > 1:
                log.warning("image '%s' has %d frames; only the first is used", path, frames)
            im.load()
            orientation = im.getexif().get(0x0112, 1)
            mode = im.mode
            arr = None
            if im.format == "PNG" and mode in ("RGB", "RGBA") and _png_is_16_bit_colour(path):
                arr = _read_16_bit_colour_png(path)
            if arr is not None:
                pass
            elif mode in ("I;16", "I;16B", "I;16L", "I;16N", "I"):
                arr = np.asarray(im)
                if arr.dtype != np.uint16:
                    if arr.min() < 0 or arr.max() > 65535:
                        raise TexfuseError(f"image '{path}': 32-bit integer values outside 0..65535 are not supported")
                    arr = arr.astype(np.uint16)
            elif mode == "F":
                arr = _float_image(np.asarray(im), f"image '{path}'")
            else:
                if mode in ("RGBA", "LA", "PA") or "transparency" in im.info:
                    log.info("image '%s': alpha channel dropped", path)
                if mode != "L" and mode != "RGB":
                    im = im.convert("L" if mode in ("1", "LA") else "RGB")
                arr = np.asarray(im)
    except TexfuseError:
        raise
    except Image.DecompressionBombError:
        raise TexfuseError(f"image '{path}' has more pixels than the limit of {max_pixels} "
                           "(raise it with max_pixels= / --max-pixels)") from None
    except UnidentifiedImageError:
        if path.suffix.lower() in (".tif", ".tiff"):
            try:
                arr = _read_tiff(path)
            except Exception as exc:  # tifffile raises many types for files it cannot read
                raise TexfuseError(f"image '{path}' could not be read as TIFF: {exc}".splitlines()[0]) from None
            if arr.ndim >= 2 and arr.shape[0] * arr.shape[1] > max_pixels:
                raise _too_many_pixels(path, arr.shape[1], arr.shape[0], max_pixels) from None
            return np.ascontiguousarray(as_image(arr, f"image '{path}'"))
        raise TexfuseError(f"image '{path}' is not a readable image (PNG, JPEG, TIFF or BMP)") from None
    except (OSError, SyntaxError, ValueError) as exc:
        raise TexfuseError(f"image '{path}' could not be read: {exc}".splitlines()[0]) from None
    arr = orient(np.asarray(arr), orientation)  # EXIF orientation, before anything else, for every input
    return np.ascontiguousarray(as_image(arr, f"image '{path}'"))  # the same shape checks as in-memory images


def orient(arr: np.ndarray, orientation) -> np.ndarray:
    """An image as its EXIF orientation tag (1..8) says it is to be shown (as ``PIL.ImageOps.exif_transpose``)."""
    if orientation == 2:
        arr = arr[:, ::-1]
    elif orientation == 4:
        arr = arr[::-1]
    elif orientation in (5, 7):  # transpose, transverse: mirrored about a diagonal
        arr = (arr if orientation == 5 else arr[::-1, ::-1]).swapaxes(0, 1)
    elif orientation in (3, 6, 8):
        arr = np.rot90(arr, {3: 2, 6: -1, 8: 1}[orientation])
    return arr


def _resize_to(image: np.ndarray, height: int, width: int) -> np.ndarray:
    from skimage.transform import resize

    out = resize(image, (height, width) + image.shape[2:], order=1, mode="edge",
                 anti_aliasing=True, preserve_range=True)
    return np.clip(np.rint(out), 0, np.iinfo(image.dtype).max).astype(image.dtype)


def _note_repeats(paths, images) -> None:
    """Log a warning for each input that is the same picture as an earlier one (a file given twice, a copy)."""
    for j in range(1, len(images)):
        for i in range(j):
            a, b = images[i], images[j]
            if a.shape == b.shape and a.dtype == b.dtype and np.array_equal(a[:1], b[:1]) and np.array_equal(a, b):
                log.warning("images '%s' and '%s' are the same picture (fusing it with itself adds nothing)",
                            paths[i], paths[j])
                break


def load_images(paths, *, resize: bool = False, allow_single: bool = False,
                max_pixels: int | None = None) -> list[np.ndarray]:
    """Read texture images from disk and check they can be fused.

    Parameters
    ----------
    paths : sequence of str or Path
        PNG, JPEG, TIFF or BMP files; 8- or 16-bit; gray, RGB or RGBA.
    resize : bool, optional
        Resize every image to the size of the first (bilinear, anti-aliased)
        instead of refusing images of different sizes.
    allow_single : bool, optional
        Accept a single image (fusion then returns it unchanged).
    max_pixels : int, optional
        Refuse an image with more pixels than this, from its header, before
        decoding it (default ``texfuse.params.MAX_PIXELS``, about 16k x 16k).

    Returns
    -------
    images : list of (H, W) or (H, W, 3) uint8 or uint16 ndarray
        Alpha is dropped (noted in the log); 16-bit files stay uint16.

    Raises
    ------
    TexfuseError
        Fewer than two images, an unreadable or truncated file, or images
        whose sizes differ (the message names every file and its size).

    Examples
    --------
    >>> images = load_images(["a.png", "b.png"])  # doctest: +SKIP
    """
    paths = [paths] if isinstance(paths, (str, Path)) else list(paths)
    check_count(len(paths), allow_single)
    images = [_read_one(p, max_pixels) for p in paths]
    _note_repeats(paths, images)
    sizes = [im.shape[:2] for im in images]
    if len(set(sizes)) > 1 and not resize:
        listing = ", ".join(f"'{p}' {w}x{h}" for p, (h, w) in zip(paths, sizes))
        raise TexfuseError(f"images differ in size: {listing} (use resize=True / --resize to resize to the first)")
    return resize_all(images)


def resize_all(images: list) -> list:
    """Every image resized (bilinear, anti-aliased) to the height and width of the first."""
    images = [as_image(im, f"images[{k}]") for k, im in enumerate(images)]
    if not images:
        return images
    h, w = images[0].shape[:2]
    if any(im.shape[:2] != (h, w) for im in images):
        images = [im if im.shape[:2] == (h, w) else _resize_to(im, h, w) for im in images]
        log.info("images resized to %dx%d", w, h)
    return images


def check_count(count: int, allow_single: bool = False) -> None:
    """Refuse fewer than two images (or none, with ``allow_single``)."""
    if count == 0:
        raise TexfuseError("no images given: fusion needs at least two")
    if count == 1 and not allow_single:
        raise TexfuseError("only one image given: fusion needs at least two (allow_single=True / --allow-single to pass one through)")


def as_image(image, name="image") -> np.ndarray:
    """Check one in-memory image: (H, W), (H, W, 3) or (H, W, 4), not empty; return uint8 or uint16.

    Alpha is dropped. bool becomes 0 / 255. Float images follow scikit-image's
    convention: values in [0, 1] (anything outside, NaN or inf is refused),
    kept at 16 bits as ``rint(v * 65535)``. Other integer types must hold
    values in 0..65535.
    """
    label = name if name.startswith("image '") else f"`{name}`"
    arr = np.asarray(image)
    if arr.ndim == 3 and arr.shape[2] == 4:
        arr = arr[:, :, :3]
    if arr.ndim not in (2, 3) or (arr.ndim == 3 and arr.shape[2] != 3):
        raise TexfuseError(f"{label} must have shape (H, W), (H, W, 3) or (H, W, 4), got {arr.shape}")
    if arr.shape[0] == 0 or arr.shape[1] == 0:
        raise TexfuseError(f"{label} is empty (shape {arr.shape})")
    if arr.dtype == np.bool_:
        arr = arr.astype(np.uint8) * 255
    elif np.issubdtype(arr.dtype, np.floating):
        arr = _float_image(arr, label)
    elif not np.issubdtype(arr.dtype, np.integer):
        raise TexfuseError(f"{label} must hold numbers, got dtype {arr.dtype}")
    elif arr.dtype not in (np.uint8, np.uint16):
        lo, hi = int(arr.min()), int(arr.max())
        if lo < 0 or hi > 65535:
            raise TexfuseError(f"{label} values must be in 0..65535, got {lo}..{hi}")
        arr = arr.astype(np.uint16 if hi > 255 else np.uint8)
    return arr


def to_gray(image, out: np.ndarray | None = None) -> np.ndarray:
    """BT.601 gray version of an image, float64 on the 0..255 scale.

    Parameters
    ----------
    image : (H, W), (H, W, 3) or (H, W, 4) ndarray
        uint8 or uint16 (or what :func:`as_image` accepts: bool, other
        integers in 0..65535, floats in [0, 1]).
    out : (H, W) float64 C-contiguous writeable ndarray, optional
        Where to write the result (for example one slice of a stack).

    Returns
    -------
    gray : (H, W) float64
        ``0.299 R + 0.587 G + 0.114 B``; for 16-bit images the luma is then divided by
        257 (equal to dividing the channels first, up to rounding).

    Raises
    ------
    TexfuseError
        A shape or dtype :func:`as_image` refuses, or an ``out`` that is not
        a C-contiguous writeable (H, W) float64 array.
    """
    arr = as_image(image)
    scale = 257.0 if arr.dtype == np.uint16 else 1.0
    if out is not None:
        if (not isinstance(out, np.ndarray) or out.dtype != np.float64 or out.shape != arr.shape[:2]
                or not out.flags.c_contiguous or not out.flags.writeable):
            got = f"{out.dtype} shape {out.shape}" if isinstance(out, np.ndarray) else type(out).__name__
            raise TexfuseError(f"`out` must be a C-contiguous writeable float64 array of shape {arr.shape[:2]}, "
                               f"got {got}")
    gray = np.empty(arr.shape[:2], dtype=np.float64) if out is None else out
    if arr.ndim == 2:
        np.copyto(gray, arr)
        if scale != 1.0:
            gray /= scale
    else:
        from ._kernels.pixel_fusion import luma_rows
        from ._threads import in_parallel

        in_parallel(luma_rows, arr.shape[0], np.ascontiguousarray(arr[:, :, :3]), scale, gray, min_chunk=16)
    return gray


def gray_u8(gray: np.ndarray) -> np.ndarray:
    """8-bit gray for the GLCM: ``clip(rint(gray), 0, 255)`` as uint8."""
    return np.clip(np.rint(gray), 0, 255).astype(np.uint8)


def to_rgb8(image: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 colour version: gray replicated, 16-bit divided by 257 and rounded."""
    arr = np.asarray(image)
    if arr.dtype == np.uint16:
        arr = np.rint(arr / 257.0).astype(np.uint8)
    if arr.ndim == 2:
        arr = np.repeat(arr[:, :, None], 3, axis=2)
    return np.ascontiguousarray(arr)
