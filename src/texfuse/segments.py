"""Segment features (SPEC stage 6): what a region of the fused texture is matched by.

A segment is one region of the fused texture's label map. Its features are
the paper's "size", "direction" and "complexity": the pixel area and bounding
box, the centroid, the principal-axis angle and elongation of its second
moments, and the GLCM entropy of the region in its chosen input. The mapping
(``texfuse.mapping``) and the region table (``texfuse.region_fusion``) use them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .charts import principal_axis


@dataclass
class Segments:
    """Features of the R segments (regions) of a fused texture.

    Attributes
    ----------
    area : (R,) int64
        Pixel count.
    bbox : (R, 4) int64
        row0, col0, row1, col1 (end exclusive).
    centroid : (R, 2) float64
        x (to the right) and y (down) in continuous pixel coordinates, pixel
        (i, j) covering [j, j + 1) x [i, i + 1).
    angle : (R,) float64
        Principal-axis angle, radians in (-pi/2, pi/2], counter-clockwise
        from the +x axis with y (v) up.
    elongation : (R,) float64
        sqrt(major / minor eigenvalue) of the second moments (each pixel a
        unit square), >= 1.
    entropy : (R,) float64
        GLCM entropy of the segment in its chosen input ("complexity").
    """

    area: np.ndarray
    bbox: np.ndarray
    centroid: np.ndarray
    angle: np.ndarray
    elongation: np.ndarray
    entropy: np.ndarray

    @property
    def count(self) -> int:
        """Number of segments R."""
        return int(self.area.shape[0])


def segment_features(labels: np.ndarray, entropy: np.ndarray | None = None) -> Segments:
    """Pixel area, bounding box, centroid, principal axis and elongation of every region.

    Parameters
    ----------
    labels : (H, W) int
        Region labels 0..R-1, every pixel labelled.
    entropy : (R,) float64, optional
        The entropy of each region in its chosen input; zeros when None.

    Returns
    -------
    Segments

    Notes
    -----
    The moments are taken in x = column, y = -row (v up), each pixel a unit
    square: the central second moments get the square's own 1/12, and the
    angle is counter-clockwise from +x with v up.

    Examples
    --------
    >>> labels = np.zeros((4, 8), np.int32)
    >>> labels[1, 1:7] = 1                       # a horizontal 1 x 6 bar
    >>> segs = segment_features(labels)
    >>> segs.area.tolist(), segs.bbox[1].tolist(), round(float(segs.elongation[1]), 9)
    ([26, 6], [1, 1, 2, 7], 6.0)
    """
    from ._kernels.mapping import segment_moments

    labels = np.ascontiguousarray(labels, dtype=np.int32)
    h, w = labels.shape
    count = int(labels.max()) + 1 if labels.size else 0
    area = np.zeros(count, dtype=np.int64)
    sums = np.zeros((count, 5))
    bbox = np.zeros((count, 4), dtype=np.int64)
    bbox[:, 0], bbox[:, 1] = h, w
    segment_moments(labels, area, sums, bbox)
    bbox[area == 0] = 0
    safe = np.maximum(area, 1).astype(np.float64)
    m = sums / safe[:, None]
    # moments in x = column, y = -row (v up); the +0.5 of pixel centres cancels in central moments,
    # and each pixel adds its own 1/12 as a unit square
    sx, sy = m[:, 0], -m[:, 1]
    cxx = m[:, 2] - sx * sx + 1.0 / 12.0
    cyy = m[:, 3] - sy * sy + 1.0 / 12.0
    cxy = -m[:, 4] - sx * sy
    angle, elongation = principal_axis(cxx, cyy, cxy)
    centroid = np.stack([sx + 0.5, -sy + 0.5], axis=1)
    ent = np.zeros(count) if entropy is None else np.asarray(entropy, dtype=np.float64)
    return Segments(area, bbox, centroid, angle, elongation, ent)


def chosen_entropy(fusion_result, count: int) -> np.ndarray:
    """(R,) float64 entropy of each region in its chosen input; zeros when the result has none."""
    try:
        entropy = np.asarray(fusion_result.entropy, dtype=np.float64)
        choice = np.asarray(fusion_result.choice, dtype=np.int64)
        return entropy[choice, np.arange(count)]
    except (AttributeError, IndexError, ValueError, TypeError):
        return np.zeros(count)
