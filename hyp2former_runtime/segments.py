"""The panoptic result's segment list, from per-query arrays (NumPy or PyTorch alike).

The one place where the per-query outputs of the panoptic merge become ``segments_info``: the
post-processing pipeline (:class:`hyp2former.modeling.PostProcessor`) and this runtime both
call :func:`segments_info`, so a segment means the same in both.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

__all__ = ["segments_info"]


def _values(a: Any) -> list:
    return a.tolist() if hasattr(a, "tolist") else list(a)


def segments_info(first: Any, category: Any, isthing: Any, score: Any, area: Any,
                  query: Sequence[int] | Any | None = None, unknown_id: int | None = None) -> list[dict]:
    """Segments in the order of their ids.

    Args:
        first: ``[N]`` int, the id of the segment each row opens (its first query), 0 for the
            others; ids are ``1..S`` in row order.
        category, isthing, score, area: ``[N]`` per row: contiguous category id, thing flag,
            competition score and the area (pixels) of the row's segment.
        query: ``[N]`` the query index of each row (``None``: the row index).
        unknown_id: the contiguous id of ``unknown``: every entry then also has ``"unknown"``
            (``True`` exactly for the unknown segments). ``None``: no such key.

    Returns:
        ``[{"id", "category_id", "isthing", "score", "area", "query"[, "unknown"]}, ...]`` with
        Python types.
    """
    ids = _values(first)
    rows = sorted((sid, r) for r, sid in enumerate(ids) if sid > 0)
    if [sid for sid, _ in rows] != list(range(1, len(rows) + 1)):
        raise ValueError(f"segment ids must be 1..{len(rows)} once each, got {[sid for sid, _ in rows]}")
    cat, thing, sc, ar = _values(category), _values(isthing), _values(score), _values(area)
    qs = list(range(len(ids))) if query is None else _values(query)
    out = [{"id": sid, "category_id": int(cat[r]), "isthing": bool(thing[r]), "score": float(sc[r]),
            "area": int(ar[r]), "query": int(qs[r])} for sid, r in rows]
    if unknown_id is not None:
        for seg in out:
            seg["unknown"] = seg["category_id"] == unknown_id
    return out
