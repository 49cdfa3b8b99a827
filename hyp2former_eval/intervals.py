"""The percentile interval of resampled totals: the one reading of an interval that the PQ
bootstrap (:mod:`.bootstrap`) and the road-anomaly metrics (:mod:`.anomaly`) share."""

from __future__ import annotations

import numpy as np

__all__ = ["percentile_interval"]


def percentile_interval(values: np.ndarray, ci: float) -> tuple[float, float]:
    """The central ``ci`` percentile interval of resampled ``values``."""
    lo, hi = np.quantile(values, [(1 - ci) / 2, (1 + ci) / 2])
    return float(lo), float(hi)
