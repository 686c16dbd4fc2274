"""``fuse()``: the image side of the pipeline, SPEC stages 1-4 in order, with timings."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class FusionResult:
    """Everything the image side of the pipeline made.

    Attributes
    ----------
    intermediate : (H, W, 3) or (H, W) uint8
        The intermediate fused (IF) image of stage 1.
    source_map : (H, W) int64
        Index of the input each IF pixel came from.
    labels : (H, W) int32
        Region label of every pixel, 0..R-1 (stage 2).
    dams : (H, W) bool
        The closed dam mask (watershed lines) used for labelling.
    choice : (R,) int64
        The input chosen for each region (stage 4).
    contrast, entropy : (K, R) float64
        GLCM features of every region in every input (stage 3).
    fused : (H, W, 3) or (H, W) uint8
        The final fused texture.
    timings : dict[str, float]
        Seconds per stage.
    params : dict
        The parameters ``fuse`` was called with.
    """

    intermediate: np.ndarray
    source_map: np.ndarray
    labels: np.ndarray
    dams: np.ndarray
    choice: np.ndarray
    contrast: np.ndarray
    entropy: np.ndarray
    fused: np.ndarray
    timings: dict = field(default_factory=dict)
    params: dict = field(default_factory=dict)

    @property
    def count(self) -> int:
        """Number of regions R."""
        return int(self.choice.shape[0])
