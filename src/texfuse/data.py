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


def focus_stack(image: np.ndarray, count: int = 3, sigma: float = 4.0) -> list[np.ndarray]:
    """``count`` differently focused captures of one image.

    Capture k is sharp in the k-th of ``count`` vertical bands and blurred
    (Gaussian, ``sigma`` pixels) elsewhere, with a soft transition, as a
    camera focused at different depths of a slanted surface would see it.
    """
    from scipy.ndimage import gaussian_filter

    if count < 1:
        raise TexfuseError(f"`count` must be >= 1, got {count}")
    img = np.asarray(image, dtype=np.float32)
    blur = gaussian_filter(img, (sigma, sigma, 0) if img.ndim == 3 else sigma)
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
