"""Strict JSON for every file the project writes: no ``NaN`` or ``Infinity`` (not JSON; a strict
parser rejects them). A non-finite float is written as ``null``; readers of numeric blocks turn
``null`` back into ``NaN`` with :func:`nan_for_null`."""

from __future__ import annotations

import json
import math
from typing import Any

__all__ = ["dumps", "nan_for_null", "strict"]


def strict(obj: Any) -> Any:
    """``obj`` with every non-finite float replaced by ``None`` (dicts, lists, tuples walked)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: strict(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [strict(v) for v in obj]
    return obj


def dumps(obj: Any, **kwargs: Any) -> str:
    """``json.dumps`` of :func:`strict` ``(obj)``; raises on anything non-finite left."""
    return json.dumps(strict(obj), allow_nan=False, **kwargs)


def nan_for_null(block: dict[str, Any]) -> dict[str, Any]:
    """A numeric block (metric name -> value) read back: ``None`` -> ``NaN``."""
    return {k: (math.nan if v is None else v) for k, v in block.items()}
