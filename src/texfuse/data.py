"""Built-in sample data: texture captures made from scikit-image's bundled photographs."""

from __future__ import annotations

import numpy as np

from .errors import TexfuseError

PHOTOS = ("astronaut", "coffee", "chelsea", "rocket", "brick", "grass", "gravel")


def _bundled_png(name: str) -> np.ndarray | None:
    """scikit-image's bundled ``data/NAME.png`` read with Pillow, or None where it is not a PNG file there.

    The same pixels as ``skimage.data.NAME()`` (tested), without importing
    ``skimage.data``, which costs the demo's start-up 0.2-0.4 s.
    """
    import importlib.util
    import os

    spec = importlib.util.find_spec("skimage")
    if spec is None or not spec.submodule_search_locations:
        return None
    path = os.path.join(list(spec.submodule_search_locations)[0], "data", name + ".png")
    if not os.path.isfile(path):
        return None
    from PIL import Image

    with Image.open(path) as im:
        return np.asarray(im)


def photo(name: str = "astronaut", size: int | None = 512) -> np.ndarray:
    """A bundled scikit-image photograph as (size, size, 3) uint8 (centre crop, resized)."""
    if name not in PHOTOS:
        raise TexfuseError(f"`name` must be one of {', '.join(PHOTOS)}, got {name!r}")
    img = _bundled_png(name)
    if img is None:
        from skimage import data

        img = getattr(data, name)()
    if img.ndim == 2:
        img = np.repeat(img[:, :, None], 3, axis=2)
    h, w = img.shape[:2]
    side = min(h, w)
    img = img[(h - side) // 2:(h - side) // 2 + side, (w - side) // 2:(w - side) // 2 + side, :3]
    if size is not None and size != side:
        from skimage.transform import resize  # 0.7 s of imports: only when a resize is needed

        img = np.clip(np.rint(resize(img, (size, size), order=1, anti_aliasing=True, preserve_range=True)),
                      0, 255).astype(np.uint8)
    return np.ascontiguousarray(img)


def _gaussian_filter(image: np.ndarray, sigma: float) -> np.ndarray:
    """A float32 image blurred along its rows and columns: ``scipy.ndimage.gaussian_filter`` bit for bit.

    ``gaussian_filter(image, (sigma, sigma, 0)[:image.ndim])`` with its
    defaults (``mode="reflect"``, ``truncate=4``), made with NumPy as scipy
    makes it: axis 0, then axis 1, each pass in float64 over the line
    extended by reflection (d c b a | a b c d), the centre tap times the
    centre value first, then the pairs of taps from the outermost inwards
    (each pair of values summed before the product), rounded to float32.
    Importing scipy.ndimage would cost the demo's start-up 0.1-0.4 s.
    """
    radius = int(4.0 * sigma + 0.5)
    x = np.arange(-radius, radius + 1)
    taps = np.exp(-0.5 / (sigma * sigma) * x ** 2)
    taps = taps / taps.sum()
    out = image
    for axis in (0, 1):
        lines = np.moveaxis(out, axis, 0).astype(np.float64)
        n = lines.shape[0]
        ext = np.pad(lines, [(radius, radius)] + [(0, 0)] * (lines.ndim - 1), mode="symmetric")
        acc = ext[radius:radius + n] * taps[radius]
        for k in range(radius, 0, -1):
            acc += (ext[radius - k:radius - k + n] + ext[radius + k:radius + k + n]) * taps[radius - k]
        out = np.moveaxis(acc.astype(np.float32), 0, axis)
    return np.ascontiguousarray(out)


def focus_stack(image: np.ndarray, count: int = 3, sigma: float = 4.0) -> list[np.ndarray]:
    """``count`` differently focused captures of one image.

    Capture k is sharp in the k-th of ``count`` vertical bands and blurred
    (Gaussian, ``sigma`` pixels) elsewhere, with a soft transition, as a
    camera focused at different depths of a slanted surface would see it.
    """
    if count < 1:
        raise TexfuseError(f"`count` must be >= 1, got {count}")
    img = np.asarray(image, dtype=np.float32)
    blur = _gaussian_filter(img, float(sigma))
    W = img.shape[1]
    x = (np.arange(W) + 0.5) / W * count
    out = []
    for k in range(count):
        # 1 inside band k, falling to 0 over a tenth of a band on each side
        d = np.maximum(0.0, np.maximum(k - x, x - (k + 1)))
        sharp = np.clip(1.0 - d * 10.0, 0.0, 1.0).astype(np.float32)
        w = sharp[None, :, None] if img.ndim == 3 else sharp[None, :]
        out.append(np.clip(np.rint(w * img + (1 - w) * blur), 0, 255).astype(np.uint8))
    return out


def demo_images(size: int = 512, count: int = 3) -> list[np.ndarray]:
    """The demo's inputs: ``count`` differently focused captures of the astronaut photograph."""
    return focus_stack(photo("astronaut", size), count)
