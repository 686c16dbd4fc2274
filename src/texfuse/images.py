"""Stage 0: load texture images, check them, make their gray versions.

Conventions (SPEC sections 0 and 9): images are NumPy arrays, row 0 at the
top, ``(H, W)`` gray or ``(H, W, 3)`` RGB; alpha is dropped. The gray version
is ITU-R BT.601 luma ``0.299 R + 0.587 G + 0.114 B`` in float64 on the 0..255
scale (16-bit images are divided by 257 first).
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from .errors import TexfuseError

log = logging.getLogger("texfuse")

#: the BT.601 luma weights, in R, G, B order
LUMA = (0.299, 0.587, 0.114)


def _read_one(path) -> np.ndarray:
    from PIL import Image, UnidentifiedImageError

    path = Path(path)
    if not path.exists():
        raise TexfuseError(f"image '{path}' does not exist")
    if path.is_dir():
        raise TexfuseError(f"image '{path}' is a folder, not an image file")
    try:
        with Image.open(path) as im:
            im.load()
            mode = im.mode
            if mode in ("I;16", "I;16B", "I;16L", "I;16N", "I"):
                arr = np.asarray(im)
                if arr.dtype != np.uint16:
                    if arr.min() < 0 or arr.max() > 65535:
                        raise TexfuseError(f"image '{path}': 32-bit integer images are not supported")
                    arr = arr.astype(np.uint16)
            elif mode == "F":
                raise TexfuseError(f"image '{path}': floating-point images are not supported")
            else:
                if mode in ("RGBA", "LA", "PA") or "transparency" in im.info:
                    log.info("image '%s': alpha channel dropped", path)
                if mode != "L" and mode != "RGB":
                    im = im.convert("L" if mode in ("1", "LA") else "RGB")
                arr = np.asarray(im)
    except TexfuseError:
        raise
    except UnidentifiedImageError:
        raise TexfuseError(f"image '{path}' is not a readable image (PNG, JPEG, TIFF or BMP)") from None
    except (OSError, SyntaxError, ValueError) as exc:
        raise TexfuseError(f"image '{path}' could not be read: {exc}") from None
    return np.ascontiguousarray(as_image(arr, str(path)))  # the same shape checks as in-memory images


def _resize_to(image: np.ndarray, height: int, width: int) -> np.ndarray:
    from skimage.transform import resize

    out = resize(image, (height, width) + image.shape[2:], order=1, mode="edge",
                 anti_aliasing=True, preserve_range=True)
    return np.clip(np.rint(out), 0, np.iinfo(image.dtype).max).astype(image.dtype)


def load_images(paths, *, resize: bool = False, allow_single: bool = False) -> list[np.ndarray]:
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
    images = [_read_one(p) for p in paths]
    sizes = [im.shape[:2] for im in images]
    if len(set(sizes)) > 1:
        if not resize:
            listing = ", ".join(f"'{p}' {w}x{h}" for p, (h, w) in zip(paths, sizes))
            raise TexfuseError(f"images differ in size: {listing} (use resize=True / --resize to resize to the first)")
        h, w = sizes[0]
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
    """Check one in-memory image: (H, W), (H, W, 3) or (H, W, 4), uint8 or uint16, not empty.

    Alpha is dropped; float images on 0..255 are rounded to uint8.
    """
    arr = np.asarray(image)
    if arr.ndim == 3 and arr.shape[2] == 4:
        arr = arr[:, :, :3]
    if arr.ndim not in (2, 3) or (arr.ndim == 3 and arr.shape[2] != 3):
        raise TexfuseError(f"`{name}` must have shape (H, W), (H, W, 3) or (H, W, 4), got {arr.shape}")
    if arr.shape[0] == 0 or arr.shape[1] == 0:
        raise TexfuseError(f"`{name}` is empty (shape {arr.shape})")
    if arr.dtype == np.bool_:
        arr = arr.astype(np.uint8) * 255
    elif np.issubdtype(arr.dtype, np.floating):
        if not np.all(np.isfinite(arr)):
            raise TexfuseError(f"`{name}` has NaN or infinite values")
        arr = np.clip(np.rint(arr), 0, 255).astype(np.uint8)
    elif arr.dtype not in (np.uint8, np.uint16):
        if arr.min() < 0 or arr.max() > 65535:
            raise TexfuseError(f"`{name}` values must be in 0..65535, got {arr.min()}..{arr.max()}")
        arr = arr.astype(np.uint16 if arr.max() > 255 else np.uint8)
    return arr


def to_gray(image, out: np.ndarray | None = None) -> np.ndarray:
    """BT.601 gray version of an image, float64 on the 0..255 scale.

    Parameters
    ----------
    image : (H, W) or (H, W, 3) uint8 or uint16 ndarray
    out : (H, W) float64 C-contiguous ndarray, optional
        Where to write the result (for example one slice of a stack).

    Returns
    -------
    gray : (H, W) float64
        ``0.299 R + 0.587 G + 0.114 B``; for 16-bit images the luma is then divided by
        257 (equal to dividing the channels first, up to rounding).
    """
    arr = np.asarray(image)
    scale = 257.0 if arr.dtype == np.uint16 else 1.0
    gray = np.empty(arr.shape[:2], dtype=np.float64) if out is None else out
    if arr.ndim == 2:
        np.copyto(gray, arr)
        if scale != 1.0:
            gray /= scale
    else:
        from ._kernels.pixel_fusion import luma

        luma(np.ascontiguousarray(arr[:, :, :3]), scale, gray)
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
