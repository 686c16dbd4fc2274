"""Pictures of intermediate results: regions in colour with dams, the decision map."""

from __future__ import annotations

import numpy as np

#: colours of inputs 0, 1, 2, ... in the decision map (matplotlib's tab10)
INPUT_COLOURS = np.array([
    [31, 119, 180], [255, 127, 14], [44, 160, 44], [214, 39, 40], [148, 103, 189],
    [140, 86, 75], [227, 119, 194], [127, 127, 127], [188, 189, 34], [23, 190, 207]], dtype=np.uint8)


def region_colours(count: int, seed: int = 7) -> np.ndarray:
    """(count, 3) uint8 distinct-looking colours, the same for the same count and seed."""
    rng = np.random.default_rng(seed)
    return rng.integers(40, 256, size=(max(count, 1), 3)).astype(np.uint8)


def segmentation_picture(labels: np.ndarray, dams: np.ndarray | None = None, dam_colour=(0, 0, 0)) -> np.ndarray:
    """Regions in random colours with the dams drawn over them; (H, W, 3) uint8."""
    pic = region_colours(int(labels.max()) + 1)[labels]
    if dams is not None:
        pic[dams] = dam_colour
    return pic


def decision_picture(labels: np.ndarray, choice: np.ndarray) -> np.ndarray:
    """Each pixel in the colour of the input its region was taken from; (H, W, 3) uint8."""
    k = np.asarray(choice)[labels]
    return INPUT_COLOURS[k % len(INPUT_COLOURS)]
