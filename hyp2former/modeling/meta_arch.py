"""The ``Hyp2Former`` meta-architecture.

With its hyperbolic parts switched off it is the Mask2Former panoptic baseline: backbone,
pixel decoder, masked-attention decoder, set criterion, and panoptic inference.
"""

from __future__ import annotations

from dataclasses import replace

import torch
from detectron2.config import configurable
from detectron2.data import MetadataCatalog
from detectron2.modeling import META_ARCH_REGISTRY, build_backbone, build_sem_seg_head
from detectron2.modeling.backbone import Backbone
from detectron2.structures import BitMasks, ImageList, Instances
from torch import Tensor, nn

from ..config_check import ConfigValueError, check_num_classes, validate_config
from ..data.catalog_check import require_metadata
from ..hyperbolic import HyperbolicBranch, build_hyperbolic_branch
from . import outputs_memo, segment_cap
from .criterion import SetCriterion
from .mask_resize import masks_at_output
from .matcher import HungarianMatcher
from .mining_extensions import KnownRejection, MaskQualityTerm, build_mining_extensions, select_queries
from .panoptic_inference import PanopticInference, QuerySelection
from .unknown_mining import HierarchyMining, build_inference_hook

__all__ = ["Hyp2Former", "build_criterion"]


def build_criterion(cfg, num_classes: int, extra_losses: dict | None = None) -> SetCriterion:
    """Mask2Former's criterion from ``MODEL.MASK_FORMER.*`` (with deep-supervision copies).

    ``extra_losses``: name -> (loss module, {loss key: weight}); their keys get the same
    deep-supervision copies.
    """
    mf = cfg.MODEL.MASK_FORMER
    for key in ("CLASS_WEIGHT", "MASK_WEIGHT", "DICE_WEIGHT", "NO_OBJECT_WEIGHT"):
        if mf[key] < 0:
            raise ValueError(f"MODEL.MASK_FORMER.{key} must be >= 0, got {mf[key]}")
    if mf.TRAIN_NUM_POINTS < 1:
        raise ValueError(f"MODEL.MASK_FORMER.TRAIN_NUM_POINTS must be >= 1, got {mf.TRAIN_NUM_POINTS}")
    matcher = HungarianMatcher(
        cost_class=mf.CLASS_WEIGHT, cost_mask=mf.MASK_WEIGHT, cost_dice=mf.DICE_WEIGHT,
        num_points=mf.TRAIN_NUM_POINTS,
    )
    weights = {"loss_ce": mf.CLASS_WEIGHT, "loss_mask": mf.MASK_WEIGHT, "loss_dice": mf.DICE_WEIGHT}
    for _, extra_weights in (extra_losses or {}).values():
        weights.update(extra_weights)
    weight_dict = dict(weights)
    if mf.DEEP_SUPERVISION:
        for i in range(mf.DEC_LAYERS - 1):
            weight_dict.update({f"{k}_{i}": v for k, v in weights.items()})
    return SetCriterion(
        num_classes, matcher, weight_dict, eos_coef=mf.NO_OBJECT_WEIGHT,
        num_points=mf.TRAIN_NUM_POINTS, oversample_ratio=mf.OVERSAMPLE_RATIO,
        importance_sample_ratio=mf.IMPORTANCE_SAMPLE_RATIO,
        extra_losses={k: fn for k, (fn, _) in (extra_losses or {}).items()},
    )


@META_ARCH_REGISTRY.register()
class Hyp2Former(nn.Module):
    """Mask2Former-style panoptic segmenter, extended by Hyp2Former's hyperbolic parts.

    Args:
        backbone: detectron2 backbone.
        sem_seg_head: ``Hyp2FormerHead`` (or any head returning the decoder dict).
        criterion: training losses.
        panoptic_inference: merges queries into a panoptic map.
        num_queries: ``Q``.
        size_divisibility: pad inputs to a multiple of this (``<= 0``: the backbone's).
        pixel_mean, pixel_std: per-channel normalisation (BGR/RGB as the config says).
        deep_supervision: whether aux stages enter the loss.
        hyperbolic: Hyp2Former's hyperbolic branch (``None``: the Mask2Former baseline).
        inference_hook: unknown mining (``None`` or ``ClosedWorld``: no unknowns).
        mining_scorer: a ``HierarchyMining`` whose ``scores`` rank the candidates in the
            diagnostics (any mining mode; ``None``: no score, e.g. the baseline).
        mining_diagnostics: inference also returns ``mining_candidates`` per image (see
            :meth:`inference`), for the open-set evaluator's AUROC of ``s``.
        known_rejection / mask_quality: the two opt-in extensions of the mining, not the
            paper's (:mod:`.mining_extensions`; ``None``: off).
        semantic_on, panoptic_on, instance_on: which outputs inference returns.
        test_topk_per_image: instances kept per image by instance inference.

    Attribute ``head_outputs_memo`` (inference only, default ``None``): a dict that memoises the
    network's outputs per input image (:mod:`.outputs_memo`), so that passes over one split that
    differ only after the network run the backbone and the head once per image.
    """

    @configurable
    def __init__(
        self,
        *,
        backbone: Backbone,
        sem_seg_head: nn.Module,
        criterion: SetCriterion,
        panoptic_inference: PanopticInference,
        num_queries: int,
        size_divisibility: int,
        pixel_mean: tuple[float, ...],
        pixel_std: tuple[float, ...],
        deep_supervision: bool = True,
        semantic_on: bool = False,
        panoptic_on: bool = True,
        instance_on: bool = False,
        test_topk_per_image: int = 100,
        hyperbolic: HyperbolicBranch | None = None,
        inference_hook: nn.Module | None = None,
        mining_scorer: nn.Module | None = None,
        mining_diagnostics: bool = False,
        known_rejection: KnownRejection | None = None,
        mask_quality: MaskQualityTerm | None = None,
    ) -> None:
        super().__init__()
        self.backbone = backbone
        self.sem_seg_head = sem_seg_head
        self.criterion = criterion
        self.panoptic_inference = panoptic_inference
        self.num_queries = num_queries
        self.size_divisibility = (
            size_divisibility if size_divisibility > 0 else backbone.size_divisibility
        )
        self.deep_supervision = deep_supervision
        self.semantic_on, self.panoptic_on, self.instance_on = semantic_on, panoptic_on, instance_on
        self.test_topk_per_image = test_topk_per_image
        self.hyperbolic = hyperbolic
        self.inference_hook = inference_hook
        self.mining_scorer = mining_scorer
        self.mining_diagnostics = mining_diagnostics
        self.known_rejection = known_rejection
        self.mask_quality = mask_quality
        self.head_outputs_memo: dict | None = None
        if getattr(inference_hook, "needs_distances", False) and hyperbolic is None:
            raise ValueError("this inference hook needs the hyperbolic branch (MODEL.HYP2FORMER.HYPERBOLIC_ON)")
        if (known_rejection is not None or mask_quality is not None) and (
                inference_hook is None or type(inference_hook).__name__ == "ClosedWorld"):
            raise ValueError("the mining extensions (known rejection, mask-quality term) need an inference hook "
                             "that finds unknowns")
        if known_rejection is not None and known_rejection.needs_distances and hyperbolic is None:
            raise ValueError("known rejection by leaf distance needs the hyperbolic branch")
        self.register_buffer("pixel_mean", torch.tensor(pixel_mean).view(-1, 1, 1), False)
        self.register_buffer("pixel_std", torch.tensor(pixel_std).view(-1, 1, 1), False)

    @classmethod
    def from_config(cls, cfg) -> dict:
        validate_config(cfg)  # every impossible value, named with its range
        mf = cfg.MODEL.MASK_FORMER
        num_classes = cfg.MODEL.SEM_SEG_HEAD.NUM_CLASSES
        meta = MetadataCatalog.get(cfg.DATASETS.TRAIN[0]) if cfg.DATASETS.TRAIN else None
        if meta is not None:
            check_num_classes(cfg, meta, cfg.DATASETS.TRAIN[0])
        backbone = build_backbone(cfg)
        head = build_sem_seg_head(cfg, backbone.output_shape())
        thing_map = getattr(meta, "thing_dataset_id_to_contiguous_id", None) if meta else None
        thing_ids = sorted(thing_map.values()) if thing_map else list(range(num_classes))
        hyperbolic, extra = None, {}
        if cfg.MODEL.HYP2FORMER.HYPERBOLIC_ON:
            if not cfg.DATASETS.TRAIN:
                raise ConfigValueError("MODEL.HYP2FORMER.HYPERBOLIC_ON needs DATASETS.TRAIN: the hierarchy is checked "
                                       "against the training dataset's classes")
            names = list(require_metadata(cfg.DATASETS.TRAIN[0], "known_classes",
                                          "the class names that the hierarchy's leaves must match"))
            if len(names) != num_classes:
                raise ConfigValueError(
                    f"MODEL.HYP2FORMER.HYPERBOLIC_ON needs the train dataset's metadata 'known_classes' "
                    f"({len(names)} names) to match MODEL.SEM_SEG_HEAD.NUM_CLASSES ({num_classes})"
                )
            hyperbolic, loss = build_hyperbolic_branch(
                cfg, mf.HIDDEN_DIM, names, [names[i] for i in thing_ids], getattr(meta, "hierarchy", ""),
            )
            extra = {"hyp": (loss, {"loss_hyp": cfg.MODEL.HYP2FORMER.LOSS.WEIGHT})}
        unknown_id = None
        if cfg.MODEL.HYP2FORMER.MINING.MODE != "closed":
            unknown_id = getattr(meta, "unknown_contiguous_id", None) if meta else None
            if unknown_id is None and cfg.DATASETS.TEST:
                unknown_id = getattr(MetadataCatalog.get(cfg.DATASETS.TEST[0]), "unknown_contiguous_id", None)
        hook = build_inference_hook(cfg, hyperbolic.hierarchy if hyperbolic is not None else None, unknown_id)
        rejection, mask_term = build_mining_extensions(cfg, thing_ids, num_classes, hyperbolic is not None)
        scorer = None
        if cfg.MODEL.HYP2FORMER.MINING.DIAGNOSTICS and hyperbolic is not None:
            scorer = hook if isinstance(hook, HierarchyMining) else HierarchyMining.from_config(
                cfg, hyperbolic.hierarchy, num_classes + 1 if unknown_id is None else unknown_id)
        return {
            "inference_hook": hook,
            "mining_scorer": scorer,
            "mining_diagnostics": bool(cfg.MODEL.HYP2FORMER.MINING.DIAGNOSTICS),
            "known_rejection": rejection,
            "mask_quality": mask_term,
            "backbone": backbone,
            "sem_seg_head": head,
            "hyperbolic": hyperbolic,
            "criterion": build_criterion(cfg, num_classes, extra),
            "panoptic_inference": PanopticInference(
                num_classes, thing_ids,
                object_mask_threshold=mf.TEST.OBJECT_MASK_THRESHOLD,
                overlap_threshold=mf.TEST.OVERLAP_THRESHOLD,
                unknown_id=unknown_id,
            ),
            "num_queries": mf.NUM_OBJECT_QUERIES,
            "size_divisibility": mf.SIZE_DIVISIBILITY,
            "pixel_mean": tuple(cfg.MODEL.PIXEL_MEAN),
            "pixel_std": tuple(cfg.MODEL.PIXEL_STD),
            "deep_supervision": mf.DEEP_SUPERVISION,
            "semantic_on": mf.TEST.SEMANTIC_ON,
            "panoptic_on": mf.TEST.PANOPTIC_ON,
            "instance_on": mf.TEST.INSTANCE_ON,
            "test_topk_per_image": cfg.TEST.DETECTIONS_PER_IMAGE,
        }

    @property
    def device(self) -> torch.device:
        return self.pixel_mean.device

    def preprocess(self, batched_inputs: list[dict]) -> ImageList:
        images = [(x["image"].to(self.device) - self.pixel_mean) / self.pixel_std for x in batched_inputs]
        return ImageList.from_tensors(images, self.size_divisibility)

    def prepare_targets(self, instances: list[Instances], images: ImageList,
                        seeds: list[int | None] | None = None) -> list[dict]:
        """Pad GT masks to the padded batch size: per image ``labels [M]``, ``masks [M, H, W]``,
        and ``seed`` (the sample's seed for the loss's random points) where ``seeds`` has one."""
        h_pad, w_pad = images.tensor.shape[-2:]
        targets = []
        for i, inst in enumerate(instances):
            inst = inst.to(self.device)
            gt = inst.gt_masks.tensor if isinstance(inst.gt_masks, BitMasks) else inst.gt_masks
            padded = torch.zeros((gt.shape[0], h_pad, w_pad), dtype=gt.dtype, device=self.device)
            padded[:, : gt.shape[1], : gt.shape[2]] = gt
            t = {"labels": inst.gt_classes, "masks": padded}
            if seeds is not None and seeds[i] is not None:
                t["seed"] = int(seeds[i])
            targets.append(t)
        return targets

    def forward(self, batched_inputs: list[dict]):
        """
        Args:
            batched_inputs: dicts from the mapper with ``image`` (``[3, H, W]`` uint8/float,
                the model's input format), ``instances`` (training: ``gt_classes [M]``,
                ``gt_masks`` ``BitMasks[M, H, W]``), optional ``height``/``width`` (output size)
                and, in training, optional ``sample_seed`` (int: seeds the random points of the
                matcher and the mask losses for this image; the training stream sets it).

        Returns:
            Training: dict of weighted losses. Inference: per image a dict with
            ``panoptic_seg`` ``(Tensor[H, W] int32, list[dict])`` and, when enabled,
            ``sem_seg`` ``[K, H, W]`` and ``instances``.
        """
        images = self.preprocess(batched_inputs)
        outputs = None if self.training else outputs_memo.recall(self.head_outputs_memo, batched_inputs, images)
        if outputs is None:
            outputs = self.network_outputs(images)
            if not self.training:
                outputs_memo.store(self.head_outputs_memo, batched_inputs, images, outputs)
        if self.training:
            if "instances" not in batched_inputs[0]:
                raise ValueError("training inputs need 'instances' (use the training mapper)")
            targets = self.prepare_targets([x["instances"] for x in batched_inputs], images,
                                           [x.get("sample_seed") for x in batched_inputs])
            if not self.deep_supervision:
                outputs = {k: v for k, v in outputs.items() if k != "aux_outputs"}
            losses = self.criterion(outputs, targets)
            weights = self.criterion.weight_dict
            unknown = sorted(set(losses) - set(weights))
            if unknown:
                raise KeyError(f"losses without a weight in weight_dict: {unknown}")
            return {k: v * weights[k] for k, v in losses.items()}
        return self.inference(batched_inputs, images, outputs)

    def network_outputs(self, images: ImageList) -> dict:
        """The decoder's outputs for a preprocessed batch (``pred_logits [B, Q, K+1]``,
        ``pred_masks [B, Q, h, w]``, ``aux_outputs``, and with the hyperbolic branch ``hyp_embed
        [B, Q, D]`` and ``hyp_proxies [P, D]``)."""
        outputs = self.sem_seg_head(self.backbone(images.tensor))
        return outputs if self.hyperbolic is None else self.hyperbolic(outputs)

    def select_unknowns(self, outputs: dict) -> tuple[QuerySelection, QuerySelection | None, Tensor | None]:
        """Known selection and the inference hook on the whole batch.

        Returns the known selection ``[B, Q]``, the hook's ``[B, Q]`` selection (or ``None``)
        and the query-proxy distances ``[B, Q, P]`` when the hyperbolic branch is on (else ``None``).
        """
        distances = None
        if self.hyperbolic is not None:
            distances = self.hyperbolic.distances(outputs["hyp_embed"], outputs["hyp_proxies"])
        known, extra = select_queries(self.panoptic_inference, self.inference_hook, self.known_rejection,
                                      self.mask_quality, outputs["pred_logits"], outputs["pred_masks"], distances)
        return known, extra, distances

    def inference(self, batched_inputs: list[dict], images: ImageList, outputs: dict) -> list[dict]:
        """Per-image outputs from the decoder's ``outputs``. Masks are upsampled to the input
        size for all queries only when semantic or instance outputs are on; panoptic alone
        upsamples just the queries in its competition (bilinear upsampling is per query, so the
        result is the same)."""
        mask_cls, low_masks = outputs["pred_logits"], outputs["pred_masks"]  # [B, Q, K+1], [B, Q, h, w]
        padded = images.tensor.shape[-2:]
        all_masks = self.semantic_on or self.instance_on

        def upsample(b: int, queries: Tensor | None, image_size, height: int, width: int) -> Tensor:
            low = low_masks[b] if queries is None else low_masks[b, queries]
            return masks_at_output(low, padded, image_size, (height, width))

        known, unknowns, distances = self.select_unknowns(outputs)
        results = []
        for b, (inp, image_size) in enumerate(zip(batched_inputs, images.image_sizes)):
            height = inp.get("height", image_size[0])
            width = inp.get("width", image_size[1])
            masks = upsample(b, None, image_size, height, width) if all_masks else None
            extra = None if unknowns is None else unknowns.image(b)
            known_b = known.image(b)
            res: dict = {}
            if self.panoptic_on:
                if masks is not None:  # the merge caps the extra selection on these masks itself
                    res["panoptic_seg"] = self.panoptic_inference(mask_cls[b], masks, extra, known_b)
                else:
                    part = known_b.keep if extra is None else known_b.keep | extra.keep
                    idx = part.nonzero().squeeze(1)
                    capped = extra is not None and extra.max_segments is not None
                    if capped and not bool(extra.keep.any()):  # no candidate: nothing to cap
                        extra, capped = replace(extra, max_segments=None), False
                    if (capped and idx.numel() * height * width >= segment_cap.MIN_ELEMENTS
                            and segment_cap.applies(low_masks.shape[-2:], padded, image_size, (height, width))):
                        # K counts segments: which candidates would win one at output resolution,
                        # decided from the low-resolution masks (the same answer, segment_cap.py);
                        # then only the known queries and the K survivors are upsampled.
                        # None: the masks' bounds show the full-resolution route below to be cheaper.
                        lowres = self.panoptic_inference.cap_extra_lowres(low_masks[b, idx], extra, known_b, idx,
                                                                          (height, width))
                        if lowres is not None:
                            extra, capped = lowres, False
                            idx = (known_b.keep | extra.keep).nonzero().squeeze(1)
                    if idx.numel() == 0:
                        pan, info = torch.zeros((height, width), dtype=torch.int32, device=self.device), []
                    else:
                        sub = upsample(b, idx, image_size, height, width)
                        first = None
                        if capped:  # the cap on these masks; when every candidate survives it,
                            # its competition is the real one
                            extra, first = self.panoptic_inference.cap_extra_with_competition(
                                sub, extra, known_b, mask_index=idx)
                        pan, info = self.panoptic_inference(mask_cls[b], sub, extra, known_b, mask_index=idx,
                                                            competition=first)
                    res["panoptic_seg"] = (pan, info)
                if extra is not None:
                    # Semantic and instance outputs show the extra (unknown) queries that won a segment.
                    segs = torch.tensor([s["query"] for s in res["panoptic_seg"][1]], dtype=torch.long,
                                        device=extra.keep.device)
                    extra = extra.only(segs[extra.keep[segs]])
            if self.semantic_on:
                res["sem_seg"] = self.semantic_inference(mask_cls[b], masks, extra)
            if self.instance_on:
                res["instances"] = self.instance_inference(mask_cls[b], masks, extra)
            if distances is not None:
                res["proxy_distances"] = distances[b]  # [Q, P]; segments_info's "query" indexes it
            if self.mining_diagnostics:
                res["mining_candidates"] = self._candidates(
                    known_b, None if distances is None else distances[b],
                    lambda q, b=b, s=image_size, h=height, w=width: upsample(b, q, s, h, w))
            results.append(res)
        return results

    def _candidates(self, known: QuerySelection, distances: Tensor | None, upsample) -> dict:
        """The queries not kept as known (every mining mode's candidates) of one image:
        ``queries [N]``, binary ``masks [N, H, W]`` (output resolution), ``s [N]`` and
        ``consistent [N]`` from the mining scorer (``None`` without one)."""
        q = (~known.keep).nonzero().squeeze(1)
        masks = upsample(q) > 0 if q.numel() else torch.zeros((0, 1, 1), dtype=torch.bool, device=self.device)
        s = consistent = None
        if self.mining_scorer is not None and distances is not None:
            s_all, cons_all, _, _ = self.mining_scorer.scores(distances)
            s, consistent = s_all[q], cons_all[q]
        return {"queries": q, "masks": masks, "s": s, "consistent": consistent}

    def semantic_inference(self, mask_cls: Tensor, masks: Tensor, extra: QuerySelection | None) -> Tensor:
        """``[K, H, W]`` class scores; with unknowns ``[K + 2, H, W]`` (slot ``K`` is no-object,
        always 0; slot ``K + 1`` is ``unknown``: the mined queries' score x mask prob)."""
        prob = masks.sigmoid()
        cls = mask_cls.softmax(-1)[:, :-1]  # [Q, K]
        if extra is not None:
            # One product for all channels: K known, no-object (0), unknown.
            unk = (extra.scores * extra.keep).to(cls)[:, None]
            cls = torch.cat([cls, torch.zeros_like(unk), unk], 1)  # [Q, K + 2]
        return torch.einsum("qc,qhw->chw", cls, prob)

    def instance_inference(self, mask_cls: Tensor, mask_pred: Tensor, extra: QuerySelection | None = None) -> Instances:
        """Top-k (query, class) pairs over thing classes, scored by class prob x mean foreground
        mask prob; mined unknown queries are appended with the unknown label and score."""
        num_classes = mask_cls.shape[-1] - 1
        scores = mask_cls.softmax(-1)[:, :-1]  # [Q, K]
        k = min(self.test_topk_per_image, scores.numel())
        top_scores, top_idx = scores.flatten().topk(k, sorted=False)
        labels = top_idx % num_classes
        query = torch.div(top_idx, num_classes, rounding_mode="floor")
        thing = self.panoptic_inference.is_thing[labels]
        top_scores, labels, query = top_scores[thing], labels[thing], query[thing]
        if extra is not None and bool(extra.keep.any()):
            uq = extra.keep.nonzero().squeeze(1)
            top_scores = torch.cat([top_scores, extra.scores[uq].to(top_scores)])
            labels = torch.cat([labels, extra.labels[uq]])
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
