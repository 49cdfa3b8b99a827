"""The float16 bins of anomaly scores: the precision of SegmentMeIfYouCan's pixel metrics
(:mod:`.anomaly`'s histograms) and of the 16-bit anomaly-map files (:mod:`.files`)."""

from __future__ import annotations

import numpy as np

__all__ = ["F16_ONE", "bin_value", "quantise"]

F16_ONE = 0x3C00  # the bit pattern of float16 1.0: non-negative float16 values order as their bits


def quantise(scores: np.ndarray | float) -> np.ndarray:
    """The bin of each score: the bit pattern of the score as float16 (round to nearest), scores
    clipped to [0, 1] (``-0.0`` made ``+0.0``); uint16 in ``[0, F16_ONE]``, ordered as the scores."""
    clipped = np.clip(np.asarray(scores, np.float64), 0.0, 1.0) + 0.0
    return clipped.astype(np.float16).view(np.uint16)


def bin_value(b: int | np.ndarray) -> np.ndarray | float:
    """The score (a float16 value) of bin ``b``."""
    return np.asarray(b, np.uint16).view(np.float16).astype(np.float64)
