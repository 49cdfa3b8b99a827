"""The post-processing pipeline: one object from the decoder's outputs to the panoptic,
semantic and instance outputs, with the unknown-mining hook at its centre.

:meth:`PostProcessor.forward` runs the stages in this order, each once, each a function of its
own module that takes the values the earlier ones made and never calls back:

1. known selection (:meth:`PostProcessor.select_known`, here): queries whose best class is not
   no-object and whose score exceeds ``object_mask_threshold`` (Mask2Former);
2. unknown mining (:class:`~.mining.UnknownMining`, ``mining.py``): the registered inference
   hook (``closed``, ``all_remaining``, ``hierarchy``) with its two opt-in options (known-side
   rejection before it, the mask-quality term after it), on the batch;
3. then per image: its masks and sizes (:class:`~.masks.ImageMasks`, ``masks.py``);
4. the cap (:func:`~.cap.cap_unknowns`, ``cap.py``): ``TOP_K_SCOPE segments`` only, of the
   unknown queries that would win a segment, the ``K`` of highest ``s``, decided from the
   low-resolution masks where that is exact and cheaper (else left to the competition);
5. the mask competition (:func:`~.competition.compete_selection`, ``competition.py``): who wins
   each output pixel, which queries make a segment (a cap left to it applied);
6. the merge (:func:`~.merge.merge_segments`, ``merge.py``): the panoptic map and its segments;
7. the semantic and instance outputs, when on (``outputs.py``), of the queries that won;
8. the after-pass (:func:`~.after.optional_outputs`, ``after.py``), once the panoptic result is
   decided: the anomaly map (:mod:`.anomaly`), the query-proxy distances and the mining
   candidates.

Stages 1-2 (:meth:`PostProcessor.select`), 4, 5 and 6 are also public methods (and
:meth:`PostProcessor.panoptic` runs 4-6 for one image), so that experiments, diagnostics and
benchmarks run or time them one by one. :meth:`PostProcessor.dense` is the same computation at
fixed shapes for one image (the exported post-processing graph). Nothing here calls back into
the meta-architecture: the network's outputs and the query-proxy distances come in as tensors.
"""

from __future__ import annotations

import torch
from detectron2.config import configurable
from torch import Tensor, nn

from .after import optional_outputs
from .anomaly import ANOMALY_MAPS, DENSE_MAPS, NEEDS_UNKNOWNS, dense_map
from .cap import cap_unknowns
from .competition import Competition, compete_selection
from .hooks import HierarchyMining
from .masks import ImageMasks
from .merge import merge_dense, merge_segments
from .mining import UnknownMining
from .outputs import instance_output, semantic_output
from .resize import masks_at_output
from .selection import QuerySelection

__all__ = ["ANOMALY_MAPS", "PostProcessor"]


class PostProcessor(nn.Module):
    """Hyp2Former's inference after the network.

    Args:
        num_classes: ``K`` known classes; logits have ``K + 1`` entries (no-object last).
        thing_ids: contiguous ids of thing classes (``unknown_id``, if set, is a thing too).
        object_mask_threshold: min known-class score of a kept query.
        overlap_threshold: min won area / original area of a segment.
        unknown_id: contiguous id of the ``unknown`` class, ``None`` in closed mode.
        mining: the unknown-mining stage (``None``: no hook, closed mode).
        diagnostics_scorer: a ``HierarchyMining`` whose ``scores`` rank the candidates in the
            mining diagnostics (any mining mode; ``None``: no score).
        mining_diagnostics: :meth:`forward` also returns ``mining_candidates`` per image.
        semantic_on, panoptic_on, instance_on: which outputs :meth:`forward` returns.
        test_topk_per_image: instances kept per image by the instance output.
        anomaly_map: one of :data:`~.anomaly.ANOMALY_MAPS`: :meth:`forward` also returns
            ``anomaly_map`` ``[H, W]`` float32 in ``[0, 1]`` (:mod:`.anomaly`); ``""``: not computed.
    """

    @configurable
    def __init__(self, *, num_classes: int, thing_ids: list[int], object_mask_threshold: float = 0.8,
                 overlap_threshold: float = 0.8, unknown_id: int | None = None, mining: UnknownMining | None = None,
                 diagnostics_scorer: HierarchyMining | None = None, mining_diagnostics: bool = False,
                 semantic_on: bool = False, panoptic_on: bool = True, instance_on: bool = False,
                 test_topk_per_image: int = 100, anomaly_map: str = "") -> None:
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
        self.mining = mining if mining is not None else UnknownMining()
        self.diagnostics_scorer = diagnostics_scorer
        self.mining_diagnostics = mining_diagnostics
        self.semantic_on, self.panoptic_on, self.instance_on = semantic_on, panoptic_on, instance_on
        self.test_topk_per_image = test_topk_per_image
        if anomaly_map not in ANOMALY_MAPS:
            raise ValueError(f"MODEL.HYP2FORMER.MINING.ANOMALY_MAP must be one of {ANOMALY_MAPS}, got {anomaly_map!r}")
        if anomaly_map in NEEDS_UNKNOWNS and unknown_id is None:
            raise ValueError(f"MODEL.HYP2FORMER.MINING.ANOMALY_MAP {anomaly_map} needs an `unknown` class "
                             f"(an open-world mining mode)")
        if anomaly_map == "hierarchy" and not isinstance(self.mining.hook, HierarchyMining):
            raise ValueError("MODEL.HYP2FORMER.MINING.ANOMALY_MAP hierarchy needs "
                             "MODEL.HYP2FORMER.MINING.MODE hierarchy")
        self.anomaly_map_kind = anomaly_map

    @classmethod
    def from_config(cls, cfg, hierarchy=None, thing_ids: list[int] | None = None,
                    unknown_id: int | None = None) -> dict:
        """From ``MODEL.MASK_FORMER.TEST.*`` and ``MODEL.HYP2FORMER.MINING.*``; ``hierarchy``:
        the hyperbolic branch's (``None`` without it); ``thing_ids``: default every class;
        ``unknown_id``: ``None`` in closed mode."""
        mf, mi = cfg.MODEL.MASK_FORMER, cfg.MODEL.HYP2FORMER.MINING
        num_classes = cfg.MODEL.SEM_SEG_HEAD.NUM_CLASSES
        thing_ids = list(range(num_classes)) if thing_ids is None else list(thing_ids)
        mining = UnknownMining.from_config(cfg, hierarchy, unknown_id, thing_ids)
        scorer = None
        if mi.DIAGNOSTICS and hierarchy is not None:
            scorer = mining.hook if isinstance(mining.hook, HierarchyMining) else HierarchyMining.from_config(
                cfg, hierarchy, num_classes + 1 if unknown_id is None else unknown_id)
        return {
            "num_classes": num_classes, "thing_ids": thing_ids,
            "object_mask_threshold": mf.TEST.OBJECT_MASK_THRESHOLD, "overlap_threshold": mf.TEST.OVERLAP_THRESHOLD,
            "unknown_id": unknown_id, "mining": mining, "diagnostics_scorer": scorer,
            "mining_diagnostics": bool(mi.DIAGNOSTICS), "semantic_on": mf.TEST.SEMANTIC_ON,
            "panoptic_on": mf.TEST.PANOPTIC_ON, "instance_on": mf.TEST.INSTANCE_ON,
            "test_topk_per_image": cfg.TEST.DETECTIONS_PER_IMAGE,
            "anomaly_map": mi.ANOMALY_MAP,
        }

    # -- stages 1 and 2: selections, on a batch ---------------------------------------------------

    def select_known(self, mask_cls: Tensor) -> QuerySelection:
        """``mask_cls`` ``[..., Q, K+1]`` logits -> the known queries kept by the threshold."""
        scores, labels = mask_cls.float().softmax(-1).max(-1)
        keep = labels.ne(self.num_classes) & (scores > self.object_mask_threshold)
        return QuerySelection(keep, labels, scores)

    def select(self, pred_logits: Tensor, pred_masks: Tensor,
               distances: Tensor | None) -> tuple[QuerySelection, QuerySelection | None]:
        """The known and the unknown selection of a batch (``[B, Q]`` each; unknown ``None``
        without unknowns): :meth:`select_known`, then the unknown-mining stage.

        Args:
            pred_logits: ``[B, Q, K+1]``; pred_masks: ``[B, Q, h, w]`` low-resolution mask logits;
            distances: ``[B, Q, P]`` query-proxy distances, or ``None`` without the hyperbolic branch.
        """
        return self.mining(pred_logits, self.select_known(pred_logits), pred_masks, distances)

    # -- stages 3 to 6: one image ------------------------------------------------------------------

    def image_masks(self, low: Tensor, padded_hw: tuple[int, int], image_hw: tuple[int, int],
                    out_hw: tuple[int, int]) -> ImageMasks:
        """Stage 3: one image's masks ``low [Q, h, w]`` with the sizes that take them to the output."""
        return ImageMasks(low, tuple(padded_hw), tuple(image_hw), tuple(out_hw))

    def cap(self, masks: ImageMasks, known: QuerySelection,
            unknown: QuerySelection | None) -> QuerySelection | None:
        """Stage 4: the unknown selection with its ``max_segments`` applied where the
        low-resolution masks decide it, else unchanged (:func:`~.cap.cap_unknowns`)."""
        return cap_unknowns(masks, known, unknown, self.overlap_threshold)

    def compete(self, masks: ImageMasks, known: QuerySelection,
                unknown: QuerySelection | None) -> tuple[Competition, QuerySelection | None]:
        """Stage 5: the mask competition and the unknown selection that entered it
        (:func:`~.competition.compete_selection`)."""
        return compete_selection(masks, known, unknown, self.overlap_threshold)

    def merge(self, competition: Competition) -> tuple[Tensor, list[dict]]:
        """Stage 6: ``panoptic_seg [H, W]`` int32 and ``segments_info`` (:func:`~.merge.merge_segments`)."""
        return merge_segments(competition, self.is_thing, self.unknown_id)

    def panoptic(self, masks: ImageMasks, known: QuerySelection,
                 unknown: QuerySelection | None) -> tuple[Tensor, list[dict]]:
        """Stages 4 to 6 of one image: ``panoptic_seg [H, W]`` int32 and ``segments_info``."""
        capped = self.cap(masks, known, unknown)
        competition, _ = self.compete(masks, known, capped)
        return self.merge(competition)

    # -- the outputs of a batch ------------------------------------------------------------------

    def forward(self, pred_logits: Tensor, pred_masks: Tensor, distances: Tensor | None,
                padded_hw: tuple[int, int], image_sizes: list[tuple[int, int]],
                out_sizes: list[tuple[int, int]]) -> list[dict]:
        """Per-image outputs of a batch: the stages of the module docstring, in order.

        Args:
            pred_logits: ``[B, Q, K+1]`` class logits; pred_masks: ``[B, Q, h, w]`` mask logits.
            distances: ``[B, Q, P]`` query-proxy distances, or ``None``.
            padded_hw: the padded batch's size; image_sizes: each image's size inside it;
            out_sizes: each image's output size.

        Returns:
            Per image a dict with ``panoptic_seg`` ``(Tensor[H, W] int32, segments_info)`` and,
            when on, ``sem_seg`` ``[K(+2), H, W]``, ``instances``, ``proxy_distances [Q, P]``
            (``segments_info``'s ``query`` indexes it) and ``mining_candidates``
            (:func:`~.after.mining_candidates`), the optional ones from the after-pass
            (:func:`~.after.optional_outputs`). Masks are upsampled for all queries only when the semantic or
            instance output is on; the panoptic output alone upsamples the competing queries.
        """
        known, unknown = self.mining(pred_logits, self.select_known(pred_logits), pred_masks, distances)  # 1, 2
        all_masks = self.semantic_on or self.instance_on
        results = []
        for b, (image_hw, out_hw) in enumerate(zip(image_sizes, out_sizes)):
            masks = ImageMasks(pred_masks[b], tuple(padded_hw), tuple(image_hw), tuple(out_hw))  # 3
            if all_masks:
                masks.full = masks.at_output()
            known_b = known.image(b)
            unknown_b = None if unknown is None else unknown.image(b)
            res: dict = {}
            panoptic = winners = None
            if self.panoptic_on:
                capped = cap_unknowns(masks, known_b, unknown_b, self.overlap_threshold)  # 4
                competition, _ = compete_selection(masks, known_b, capped, self.overlap_threshold)  # 5
                panoptic = res["panoptic_seg"] = merge_segments(competition, self.is_thing, self.unknown_id)  # 6
                if unknown_b is not None:
                    # Semantic and instance outputs show the unknown queries that won a segment.
                    segs = torch.tensor([s["query"] for s in panoptic[1]], dtype=torch.long,
                                        device=unknown_b.keep.device)
                    winners = unknown_b.only(segs[unknown_b.keep[segs]])
            shown = unknown_b if winners is None else winners
            if self.semantic_on:  # 7
                res["sem_seg"] = semantic_output(pred_logits[b], masks.full, shown)
            if self.instance_on:
                res["instances"] = instance_output(pred_logits[b], masks.full, self.is_thing,
                                                   self.test_topk_per_image, shown)
            res.update(optional_outputs(  # 8
                anomaly_map=self.anomaly_map_kind, candidates=self.mining_diagnostics, scorer=self.diagnostics_scorer,
                mask_cls=pred_logits[b], mask_logits=pred_masks[b], masks=masks, known=known_b, unknown=unknown_b,
                panoptic=panoptic, distances=None if distances is None else distances[b]))
            results.append(res)
        return results

    # -- the exported post-processing ----------------------------------------------------------

    def dense(self, pred_logits: Tensor, pred_masks: Tensor, distances: Tensor | None, padded_hw: tuple[int, int],
              image_hw: tuple[int, int], out_hw: tuple[int, int]) -> tuple[Tensor, ...]:
        """The panoptic output of one image at fixed shapes (no data-dependent shapes or branches):
        ``pred_logits [1, Q, K+1]``, ``pred_masks [1, Q, h, w]``, ``distances [1, Q, P]`` or
        ``None`` -> ``panoptic [H_out, W_out]`` int32 and per query ``[Q]`` ``first``,
        ``category``, ``isthing``, ``score``, ``area`` (:func:`~.merge.merge_dense`), and with a
        dense anomaly map on (:data:`~.anomaly.DENSE_MAPS`), the map ``[H_out, W_out]`` float32
        last. The same segments (and map) as :meth:`forward`. The ``segment`` map has no
        fixed-shape form here: refused."""
        if self.anomaly_map_kind == "segment":
            raise ValueError(f"the exported post-processing gives the dense anomaly maps only: export with "
                             f"MODEL.HYP2FORMER.MINING.ANOMALY_MAP one of {DENSE_MAPS} (or '')")
        masks = masks_at_output(pred_masks[0], padded_hw, image_hw, out_hw, always_resize=True)
        known, unknown = self.select(pred_logits, pred_masks, distances)  # [1, Q]
        unknown_0 = None if unknown is None else unknown.image(0)
        out = merge_dense(masks, known.image(0), unknown_0, self.is_thing, self.overlap_threshold)
        if self.anomaly_map_kind == "":
            return out
        amap = dense_map(self.anomaly_map_kind, pred_logits[0], pred_masks[0], unknown_0, padded_hw, image_hw, out_hw,
                         always_resize=True)
        return (*out, amap)
