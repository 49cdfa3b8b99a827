"""Panoptic inference: turn per-query classes and masks into one panoptic map.

Mask2Former's rule, vectorised: keep queries whose label is not no-object and whose score
exceeds ``object_mask_threshold``; every pixel goes to the kept query with the largest
``score * mask_prob``; a segment survives when its won area (where its own mask is ≥ 0.5) is
non-empty and won area / original area ≥ ``overlap_threshold``; segments of the same stuff
class merge into one.

Extra segments (Hyp2Former's ``unknown`` instances) join the same competition through
``extra``: a selection of queries with their own labels and scores, decided by an inference
hook before the merge.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor, nn

__all__ = ["PanopticInference", "QuerySelection"]


@dataclass
class QuerySelection:
    """Queries that enter the mask competition.

    Attributes:
        keep: ``[Q]`` bool.
        labels: ``[Q]`` long, contiguous class ids (meaningful where ``keep``).
        scores: ``[Q]`` float, the score used in the competition.
    """

    keep: Tensor
    labels: Tensor
    scores: Tensor


class PanopticInference(nn.Module):
    """Vectorised panoptic merge.

    Args:
        num_classes: ``K`` known classes; logits have ``K + 1`` entries (no-object last).
        thing_ids: contiguous ids of thing classes (``unknown_id``, if set, is a thing too).
        object_mask_threshold: min known-class score of a kept query.
        overlap_threshold: min won area / original area of a segment.
        unknown_id: contiguous id of the ``unknown`` class, ``None`` in closed mode.
    """

    def __init__(
        self,
        num_classes: int,
        thing_ids: list[int],
        object_mask_threshold: float = 0.8,
        overlap_threshold: float = 0.8,
        unknown_id: int | None = None,
    ) -> None:
        super().__init__()
        if not 0.0 <= object_mask_threshold <= 1.0:
            raise ValueError(f"object_mask_threshold must be in [0, 1], got {object_mask_threshold}")
        if not 0.0 <= overlap_threshold <= 1.0:
            raise ValueError(f"overlap_threshold must be in [0, 1], got {overlap_threshold}")
        if unknown_id is not None and unknown_id == num_classes:
            raise ValueError(f"unknown_id must differ from the no-object index {num_classes}")
        bad = [t for t in thing_ids if not 0 <= t < num_classes]
        if bad:
            raise ValueError(f"thing_ids {bad} outside [0, {num_classes})")
        self.num_classes = num_classes
        self.object_mask_threshold = object_mask_threshold
        self.overlap_threshold = overlap_threshold
        self.unknown_id = unknown_id
        n_ids = max(num_classes, (unknown_id or 0)) + 1
        is_thing = torch.zeros(n_ids, dtype=torch.bool)
        is_thing[list(thing_ids)] = True
        if unknown_id is not None:
            is_thing[unknown_id] = True
        self.register_buffer("is_thing", is_thing, persistent=False)

    def select_known(self, mask_cls: Tensor) -> QuerySelection:
        """``mask_cls`` ``[Q, K+1]`` logits -> the known queries kept by the threshold."""
        scores, labels = mask_cls.float().softmax(-1).max(-1)
        keep = labels.ne(self.num_classes) & (scores > self.object_mask_threshold)
        return QuerySelection(keep, labels, scores)

    def forward(
        self, mask_cls: Tensor, mask_pred: Tensor, extra: QuerySelection | None = None,
        known: QuerySelection | None = None,
    ) -> tuple[Tensor, list[dict]]:
        """
        Args:
            mask_cls: ``[Q, K+1]`` class logits of one image.
            mask_pred: ``[Q, H, W]`` mask logits at output resolution.
            extra: more queries (e.g. unknowns) with their labels/scores; they override the
                known selection where both keep a query.
            known: ``select_known(mask_cls)`` when the caller already has it.

        Returns:
            ``panoptic_seg [H, W]`` int32 (0 = void) and ``segments_info``: per segment
            ``{"id", "category_id", "isthing", "score", "area", "query"}`` (contiguous category ids;
            ``query``: index of the segment's first query).
        """
        sel = known if known is not None else self.select_known(mask_cls)
        keep, labels, scores = sel.keep, sel.labels, sel.scores
        if extra is not None:
            labels = torch.where(extra.keep, extra.labels, labels)
            scores = torch.where(extra.keep, extra.scores.to(scores), scores)
            keep = keep | extra.keep
        h, w = mask_pred.shape[-2:]
        panoptic = torch.zeros((h, w), dtype=torch.int32, device=mask_pred.device)
        idx = keep.nonzero().squeeze(1)
        if idx.numel() == 0:
            return panoptic, []
        cur_scores, cur_labels = scores[idx], labels[idx]
        probs = mask_pred[idx].float().sigmoid()  # [N, H, W]
        n = idx.numel()
        winner = (cur_scores[:, None, None] * probs).argmax(0)  # [H, W]
        fg = probs >= 0.5
        won_fg = torch.gather(fg, 0, winner[None])[0]  # winner's own mask >= 0.5
        won_area = torch.bincount(winner.flatten(), minlength=n)
        final_area = torch.bincount(winner[won_fg], minlength=n)
        orig_area = fg.flatten(1).sum(1)
        valid = (won_area > 0) & (orig_area > 0) & (final_area > 0)
        valid &= won_area.float() >= self.overlap_threshold * orig_area.float()
        if not bool(valid.any()):
            return panoptic, []

        # Segment ids: things one per query, stuff one per class; numbered 1.. in the order
        # of their first query.
        vi = valid.nonzero().squeeze(1)
        vlabels = cur_labels[vi]
        is_thing = self.is_thing[vlabels]
        order = torch.arange(vi.numel(), device=vi.device)
        key = torch.where(is_thing, self.is_thing.numel() + order, vlabels)
        uniq, inverse = torch.unique(key, return_inverse=True)
        first = torch.full((uniq.numel(),), vi.numel(), dtype=torch.long, device=vi.device)
        first = first.scatter_reduce(0, inverse, order, reduce="amin")
        rank = torch.empty_like(first)
        rank[first.argsort()] = torch.arange(first.numel(), device=first.device)
        seg_of_query = torch.zeros(n, dtype=torch.int32, device=vi.device)
        seg_of_query[vi] = (rank[inverse] + 1).to(torch.int32)
        panoptic = torch.where(won_fg, seg_of_query[winner], panoptic)
        areas = torch.bincount(panoptic.flatten().long(), minlength=uniq.numel() + 1)

        seg_first = vi[first.sort().values]  # first query of each segment, by segment id
        info = []
        for sid, q in enumerate(seg_first.tolist(), start=1):
            lab = int(cur_labels[q])
            info.append(
                {
                    "id": sid,
                    "category_id": lab,
                    "isthing": bool(self.is_thing[lab]),
                    "score": float(cur_scores[q]),
                    "area": int(areas[sid]),
                    "query": int(idx[q]),
                }
            )
        return panoptic, info
