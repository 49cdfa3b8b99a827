"""The COCO panoptic PNG codec: segment ids ``[H, W]`` <-> RGB ``[H, W, 3]`` (``id = R + 256 G
+ 256² B``), the format of every panoptic PNG the project reads or writes (datasets, predictions,
the evaluator's inputs)."""

from __future__ import annotations

import numpy as np

__all__ = ["id2rgb", "rgb2id"]


def id2rgb(ids: np.ndarray) -> np.ndarray:
    """Segment ids ``[H, W]`` (non-negative, < 256³) -> COCO panoptic RGB ``[H, W, 3]`` uint8."""
    ids = np.asarray(ids).astype(np.int64)
    return np.stack([ids % 256, ids // 256 % 256, ids // 65536 % 256], -1).astype(np.uint8)


def rgb2id(rgb: np.ndarray) -> np.ndarray:
    """COCO panoptic RGB ``[H, W, 3]`` (channel order R, G, B) -> segment ids ``[H, W]`` int64."""
    rgb = np.asarray(rgb).astype(np.int64)
    return rgb[..., 0] + 256 * rgb[..., 1] + 65536 * rgb[..., 2]
