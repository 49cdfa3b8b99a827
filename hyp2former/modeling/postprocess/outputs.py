"""The semantic and instance outputs of the pipeline, from every query's mask at output
resolution (only when ``MODEL.MASK_FORMER.TEST.SEMANTIC_ON`` / ``INSTANCE_ON``)."""

from __future__ import annotations

import torch
from detectron2.structures import BitMasks, Instances
from torch import Tensor

from .selection import QuerySelection

__all__ = ["instance_output", "semantic_output"]


def semantic_output(mask_cls: Tensor, masks: Tensor, unknown: QuerySelection | None) -> Tensor:
    """``mask_cls [Q, K+1]`` logits and ``masks [Q, H, W]`` logits -> ``[K, H, W]`` class
    scores; with unknowns ``[K + 2, H, W]`` (slot ``K`` is no-object, always 0; slot ``K + 1``
    is ``unknown``: the unknown queries' score x mask prob)."""
    prob = masks.sigmoid()
    cls = mask_cls.softmax(-1)[:, :-1]  # [Q, K]
    if unknown is not None:
        # One product for all channels: K known, no-object (0), unknown.
        unk = (unknown.scores * unknown.keep).to(cls)[:, None]
        cls = torch.cat([cls, torch.zeros_like(unk), unk], 1)  # [Q, K + 2]
    return torch.einsum("qc,qhw->chw", cls, prob)


def instance_output(mask_cls: Tensor, mask_pred: Tensor, is_thing: Tensor, top_k: int,
                    unknown: QuerySelection | None = None) -> Instances:
    """Top-``top_k`` (query, class) pairs over thing classes (``is_thing [C]``), scored by class
    prob x mean foreground mask prob; the unknown queries are appended with their label and
    score. ``mask_pred``: ``[Q, H, W]`` logits."""
    num_classes = mask_cls.shape[-1] - 1
    scores = mask_cls.softmax(-1)[:, :-1]  # [Q, K]
    k = min(top_k, scores.numel())
    top_scores, top_idx = scores.flatten().topk(k, sorted=False)
    labels = top_idx % num_classes
    query = torch.div(top_idx, num_classes, rounding_mode="floor")
    thing = is_thing[labels]
    top_scores, labels, query = top_scores[thing], labels[thing], query[thing]
    if unknown is not None and bool(unknown.keep.any()):
        uq = unknown.keep.nonzero().squeeze(1)
        top_scores = torch.cat([top_scores, unknown.scores[uq].to(top_scores)])
        labels = torch.cat([labels, unknown.labels[uq]])
        query = torch.cat([query, uq])
    masks = mask_pred[query]
    binary = (masks > 0).float()
    mask_score = (masks.sigmoid() * binary).flatten(1).sum(1) / (binary.flatten(1).sum(1) + 1e-6)
    result = Instances(mask_pred.shape[-2:])
    result.pred_masks = binary
    result.pred_boxes = BitMasks(binary > 0).get_bounding_boxes()
    result.scores = top_scores * mask_score
    result.pred_classes = labels
    return result
