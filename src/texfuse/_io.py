"""Atomic output: every file texfuse writes goes to a temporary file first.

A reader never sees a half-written file, and an interrupted run leaves the old
file (or nothing) in place.
"""

from __future__ import annotations

import contextlib
import functools
import io
import os
import tempfile
from pathlib import Path

import numpy as np

from .errors import TexfuseError

#: zlib level of every PNG texfuse writes: 3-4 x faster to write than 6, files about a fifth larger
PNG_LEVEL = 1


def check_output_path(path, what="output") -> Path:
    """Return ``path`` as a Path after checking that its folder exists and is writable."""
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise TexfuseError(f"{what} '{path}': folder '{parent}' does not exist")
    if not os.access(parent, os.W_OK):
        raise TexfuseError(f"{what} '{path}': folder '{parent}' is not writable")
    if path.is_dir():
        raise TexfuseError(f"{what} '{path}' is a folder, not a file")
    return path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_path(path, what="output"):
    """Yield a temporary path beside ``path``; rename it onto ``path`` on success.

    On any exception the temporary file is removed and ``path`` is untouched;
    a file system error names ``path``, not the temporary file.
    """
    path = check_output_path(path, what)
    tmp = None
    try:
        # the temporary name stays short, so a long output name does not become too long a temporary one
        fd, tmp = tempfile.mkstemp(prefix=f".{path.stem[:60]}.", suffix=".part" + path.suffix[:16],
                                   dir=path.parent)
        os.close(fd)
        tmp = Path(tmp)
        yield tmp
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give the file the usual mode
        os.replace(tmp, path)
    except OSError as exc:
        if exc.filename is None or Path(exc.filename).name.endswith(".part" + path.suffix[:16]):
            exc.filename = str(path)
        raise
    finally:
        if tmp is not None and tmp.exists():
            tmp.unlink()


@functools.lru_cache(maxsize=None)
def _writes_rgb(fmt: str) -> bool:
    """True when Pillow can write an RGB image as ``fmt`` (a 1 x 1 one is encoded to find out)."""
    from PIL import Image

    try:
        Image.new("RGB", (1, 1)).save(io.BytesIO(), format=fmt)
    except Exception:  # noqa: BLE001 - Pillow says "no" with KeyError, ValueError, OSError, ...
        return False
    return True


def image_format(path, what="output image") -> str:
    """Pillow's format name for ``path``'s suffix, or a TexfuseError naming the file.

    A suffix Pillow knows but cannot write an RGB image in (.fits, .xbm, ...) is refused too.
    """
    from PIL import Image

    path = Path(path)
    fmt = Image.registered_extensions().get(path.suffix.lower())
    if fmt is None:
        raise TexfuseError(f"{what} '{path}': unknown image format '{path.suffix}' (use .png, .jpg, .tif or .bmp)")
    if not _writes_rgb(fmt):
        raise TexfuseError(f"{what} '{path}': texfuse cannot write {path.suffix} images (use .png, .jpg, .tif or .bmp)")
    return fmt


def save_image(path, image, what="output image") -> Path:
    """Write an (H, W) or (H, W, 3|4) uint8 image atomically; the format follows the suffix."""
    from PIL import Image

    image = np.asarray(image)
    if image.dtype != np.uint8:
        image = np.clip(np.rint(image), 0, 255).astype(np.uint8)
    path = Path(path)
    fmt = image_format(path, what)
    options = {}
    if fmt == "PNG":
        options["compress_level"] = PNG_LEVEL
    with atomic_path(path, what) as tmp:
        Image.fromarray(np.ascontiguousarray(image)).save(tmp, format=fmt, **options)
    return path


def save_images(items, what="output image") -> list[Path]:
    """``save_image`` for each (path, image) of ``items``, encoded at once on the shared thread pool."""
    from ._threads import map_tasks

    return map_tasks(lambda item: save_image(item[0], item[1], what), list(items))


def save_text(path, text: str, what="output") -> Path:
    """Write a text file atomically."""
    with atomic_path(path, what) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)
