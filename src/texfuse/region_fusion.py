"""Stage 4: choose an input for each region by its GLCM features -> the fused texture."""

from __future__ import annotations

import numpy as np

from .params import SELECTS, FusionParams, check_value
from .pixel_fusion import gather


def _normalised(feature: np.ndarray) -> np.ndarray:
    """feature / its max over the inputs, per region; 0 where that max is 0."""
    top = feature.max(axis=0, keepdims=True)
    return np.divide(feature, top, out=np.zeros_like(feature, dtype=np.float64), where=top > 0)


def choose_regions(contrast: np.ndarray, entropy: np.ndarray, select: str = "both",
                   eligible: np.ndarray | None = None) -> np.ndarray:
    """The input with the best score for each region.

    Parameters
    ----------
    contrast, entropy : (K, R) float64
        GLCM features of every region in every input.
    select : {"both", "contrast", "entropy"}
        ``both``: score_k = C_k / max_j C_j + E_k / max_j E_j (a term is 0
        where its max is 0); the others use one feature. Ties: lowest k.
    eligible : (K, R) bool, optional
        Which inputs may supply each region (after alignment: the inputs
        that cover the whole region); the maxima run over those only. Every
        region needs one eligible input (input 0 covers everything).

    Returns
    -------
    choice : (R,) int64
    """
    check_value(FusionParams, "select", select)
    if eligible is not None:
        contrast = np.where(eligible, contrast, 0.0)
        entropy = np.where(eligible, entropy, 0.0)
    if select == "contrast":
        score = contrast
    elif select == "entropy":
        score = entropy
    else:
        score = _normalised(contrast) + _normalised(entropy)
    if eligible is not None:
        score = np.where(eligible, score, -np.inf)
    return np.argmax(score, axis=0).astype(np.int64)  # first maximum: lowest k


def fused_texture(colour: np.ndarray, labels: np.ndarray, choice: np.ndarray, feather: float = 0.0) -> np.ndarray:
    """The fused texture: each region's pixels, in colour, from its chosen input.

    Parameters
    ----------
    colour : (K, H, W, 3) uint8, or a sequence of K (H, W, 3) uint8 images
    labels : (H, W) int32
    choice : (R,) int
    feather : float
        0 (default) pastes regions as they are. A positive value blends
        across region borders: each input's weight is its decision mask
        smoothed by a Gaussian of that standard deviation in pixels.

    Returns
    -------
    fused : (H, W, 3) uint8
    """
    if feather <= 0:
        return gather(colour, labels, choice)
    decision = np.asarray(choice, dtype=np.int32)[labels]
    from scipy.ndimage import gaussian_filter

    acc = np.zeros(colour[0].shape, dtype=np.float32)
    total = np.zeros(colour[0].shape[:2], dtype=np.float32)
    for k in range(len(colour)):
        w = gaussian_filter((decision == k).astype(np.float32), feather, mode="nearest")
        acc += w[:, :, None] * colour[k]
        total += w
    return np.clip(np.rint(acc / np.maximum(total, 1e-12)[:, :, None]), 0, 255).astype(np.uint8)


def region_table(labels: np.ndarray, choice: np.ndarray, contrast: np.ndarray, entropy: np.ndarray) -> dict:
    """Per-region table: area, bounding box, centroid, chosen input and all features.

    Returns
    -------
    dict of column name -> (R,) array
        ``region``, ``area``, ``row0``, ``col0``, ``row1``, ``col1`` (bounding
        box, exclusive ends), ``centroid_row``, ``centroid_col`` (mean pixel
        index), ``angle`` and ``elongation`` of the principal axis (as
        ``mapping.segment_features``), ``choice``, and ``contrast_k`` and
        ``entropy_k`` for every input k.
    """
    from .segments import segment_features

    segs = segment_features(labels)
    table = {
        "region": np.arange(len(choice)),
        "area": segs.area,
        "row0": segs.bbox[:, 0], "col0": segs.bbox[:, 1], "row1": segs.bbox[:, 2], "col1": segs.bbox[:, 3],
        # segment_features' centroids are continuous (pixel (i, j) covers [j, j+1) x [i, i+1))
        "centroid_row": segs.centroid[:, 1] - 0.5,
        "centroid_col": segs.centroid[:, 0] - 0.5,
        "angle": segs.angle,
        "elongation": segs.elongation,
        "choice": np.asarray(choice),
    }
    for k in range(contrast.shape[0]):
        table[f"contrast_{k}"] = contrast[k]
    for k in range(entropy.shape[0]):
        table[f"entropy_{k}"] = entropy[k]
    return table


def table_csv(table: dict) -> str:
    """The region table as CSV text (header row, then one row per region)."""
    names = list(table)
    cols = [table[n] for n in names]
    lines = [",".join(names)]
    fmt = [("{:.10g}" if np.issubdtype(np.asarray(c).dtype, np.floating) else "{}") for c in cols]
    for row in zip(*cols):
        lines.append(",".join(f.format(v) for f, v in zip(fmt, row)))
    return "\n".join(lines) + "\n"
