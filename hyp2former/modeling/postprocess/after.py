"""The after-pass: the optional outputs of one image, computed once its panoptic result is decided,
from the final selections and the masks (nothing here feeds a stage before it).

- ``anomaly_map`` (``MODEL.HYP2FORMER.MINING.ANOMALY_MAP``): a dense map from the class logits,
  the mask logits and the unknown selection (:func:`~.anomaly.dense_map`, the one form that the
  exported graph calls too), or the ``segment`` map from the panoptic result
  (:func:`~.anomaly.segment_map`);
- ``proxy_distances`` ``[Q, P]``: the query-proxy distances (``segments_info``'s ``query``
  indexes them);
- ``mining_candidates`` (``MODEL.HYP2FORMER.MINING.DIAGNOSTICS``): every query not kept as known,
  its binary mask at output resolution and the diagnostics scorer's ``s`` and object consistency
  (:func:`mining_candidates`).
"""

from __future__ import annotations

import torch
from torch import Tensor

from .anomaly import DENSE_MAPS, dense_map, segment_map
from .hooks import HierarchyMining
from .masks import ImageMasks
from .selection import QuerySelection

__all__ = ["mining_candidates", "optional_outputs"]


def mining_candidates(masks: ImageMasks, known: QuerySelection, distances: Tensor | None,
                      scorer: HierarchyMining | None) -> dict:
    """The queries not kept as known (every mining mode's candidates) of one image: ``queries
    [N]``, binary ``masks [N, H, W]`` (output resolution), ``s [N]`` and ``consistent [N]`` from
    ``scorer`` (``None`` without one or without ``distances [Q, P]``)."""
    q = (~known.keep).nonzero().squeeze(1)
    if q.numel():
        binary = masks.at_output(q) > 0
    else:
        binary = torch.zeros((0, 1, 1), dtype=torch.bool, device=masks.low.device)
    s = consistent = None
    if scorer is not None and distances is not None:
        s_all, cons_all, _, _ = scorer.scores(distances)
        s, consistent = s_all[q], cons_all[q]
    return {"queries": q, "masks": binary, "s": s, "consistent": consistent}


def optional_outputs(*, anomaly_map: str, candidates: bool, scorer: HierarchyMining | None, mask_cls: Tensor,
                     mask_logits: Tensor, masks: ImageMasks, known: QuerySelection, unknown: QuerySelection | None,
                     panoptic: tuple[Tensor, list[dict]] | None, distances: Tensor | None) -> dict:
    """One image's optional outputs (module docstring): ``mask_cls [Q, K+1]``, ``mask_logits
    [Q, h, w]``, its masks, the known and unknown selections (the unknown one before any cap),
    its panoptic result (``None`` when off: no ``segment`` map) and ``distances [Q, P]`` or
    ``None``. ``anomaly_map``: the map's kind (``''``: none); ``candidates``: with
    ``mining_candidates``."""
    out: dict = {}
    if anomaly_map in DENSE_MAPS:
        out["anomaly_map"] = dense_map(anomaly_map, mask_cls, mask_logits, unknown, masks.padded_hw, masks.image_hw,
                                       masks.out_hw)
    elif anomaly_map == "segment" and panoptic is not None:
        out["anomaly_map"] = segment_map(masks, unknown, panoptic)
    if distances is not None:
        out["proxy_distances"] = distances
    if candidates:
        out["mining_candidates"] = mining_candidates(masks, known, distances, scorer)
    return out
