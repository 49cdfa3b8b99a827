"""The ``Hyp2Former`` meta-architecture.

With its hyperbolic parts switched off it is the Mask2Former panoptic baseline: backbone,
pixel decoder, masked-attention decoder, set criterion, and panoptic inference.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from detectron2.config import configurable
from detectron2.data import MetadataCatalog
from detectron2.modeling import META_ARCH_REGISTRY, build_backbone, build_sem_seg_head
from detectron2.modeling.backbone import Backbone
from detectron2.modeling.postprocessing import sem_seg_postprocess
from detectron2.structures import BitMasks, ImageList, Instances
from torch import Tensor, nn

from .criterion import SetCriterion
from .matcher import HungarianMatcher
from .panoptic_inference import PanopticInference

__all__ = ["Hyp2Former", "build_criterion"]


def build_criterion(cfg, num_classes: int) -> SetCriterion:
    """Mask2Former's criterion from ``MODEL.MASK_FORMER.*`` (with deep-supervision copies)."""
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
    weight_dict = dict(weights)
    if mf.DEEP_SUPERVISION:
        for i in range(mf.DEC_LAYERS - 1):
            weight_dict.update({f"{k}_{i}": v for k, v in weights.items()})
    return SetCriterion(
        num_classes, matcher, weight_dict, eos_coef=mf.NO_OBJECT_WEIGHT,
        num_points=mf.TRAIN_NUM_POINTS, oversample_ratio=mf.OVERSAMPLE_RATIO,
        importance_sample_ratio=mf.IMPORTANCE_SAMPLE_RATIO,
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
        semantic_on, panoptic_on, instance_on: which outputs inference returns.
        test_topk_per_image: instances kept per image by instance inference.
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
        self.register_buffer("pixel_mean", torch.tensor(pixel_mean).view(-1, 1, 1), False)
        self.register_buffer("pixel_std", torch.tensor(pixel_std).view(-1, 1, 1), False)

    @classmethod
    def from_config(cls, cfg) -> dict:
        mf = cfg.MODEL.MASK_FORMER
        num_classes = cfg.MODEL.SEM_SEG_HEAD.NUM_CLASSES
        if num_classes < 1:
            raise ValueError(f"MODEL.SEM_SEG_HEAD.NUM_CLASSES must be >= 1, got {num_classes}")
        if mf.NUM_OBJECT_QUERIES < 1:
            raise ValueError(f"MODEL.MASK_FORMER.NUM_OBJECT_QUERIES must be >= 1, got {mf.NUM_OBJECT_QUERIES}")
        backbone = build_backbone(cfg)
        head = build_sem_seg_head(cfg, backbone.output_shape())
        meta = MetadataCatalog.get(cfg.DATASETS.TRAIN[0]) if cfg.DATASETS.TRAIN else None
        thing_map = getattr(meta, "thing_dataset_id_to_contiguous_id", None) if meta else None
        thing_ids = sorted(thing_map.values()) if thing_map else list(range(num_classes))
        return {
            "backbone": backbone,
            "sem_seg_head": head,
            "criterion": build_criterion(cfg, num_classes),
            "panoptic_inference": PanopticInference(
                num_classes, thing_ids,
                object_mask_threshold=mf.TEST.OBJECT_MASK_THRESHOLD,
                overlap_threshold=mf.TEST.OVERLAP_THRESHOLD,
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

    def prepare_targets(self, instances: list[Instances], images: ImageList) -> list[dict]:
        """Pad GT masks to the padded batch size: per image ``labels [M]``, ``masks [M, H, W]``."""
        h_pad, w_pad = images.tensor.shape[-2:]
        targets = []
        for inst in instances:
            inst = inst.to(self.device)
            gt = inst.gt_masks.tensor if isinstance(inst.gt_masks, BitMasks) else inst.gt_masks
            padded = torch.zeros((gt.shape[0], h_pad, w_pad), dtype=gt.dtype, device=self.device)
            padded[:, : gt.shape[1], : gt.shape[2]] = gt
            targets.append({"labels": inst.gt_classes, "masks": padded})
        return targets

    def forward(self, batched_inputs: list[dict]):
        """
        Args:
            batched_inputs: dicts from the mapper with ``image`` (``[3, H, W]`` uint8/float,
                the model's input format), ``instances`` (training: ``gt_classes [M]``,
                ``gt_masks`` ``BitMasks[M, H, W]``), optional ``height``/``width`` (output size).

        Returns:
            Training: dict of weighted losses. Inference: per image a dict with
            ``panoptic_seg`` ``(Tensor[H, W] int32, list[dict])`` and, when enabled,
            ``sem_seg`` ``[K, H, W]`` and ``instances``.
        """
        images = self.preprocess(batched_inputs)
        features = self.backbone(images.tensor)
        outputs = self.sem_seg_head(features)
        if self.training:
            if "instances" not in batched_inputs[0]:
                raise ValueError("training inputs need 'instances' (use the training mapper)")
            targets = self.prepare_targets([x["instances"] for x in batched_inputs], images)
            if not self.deep_supervision:
                outputs = {k: v for k, v in outputs.items() if k != "aux_outputs"}
            losses = self.criterion(outputs, targets)
            weights = self.criterion.weight_dict
            unknown = sorted(set(losses) - set(weights))
            if unknown:
                raise KeyError(f"losses without a weight in weight_dict: {unknown}")
            return {k: v * weights[k] for k, v in losses.items()}
        return self.inference(batched_inputs, images, outputs)

    def inference(self, batched_inputs: list[dict], images: ImageList, outputs: dict) -> list[dict]:
        mask_cls = outputs["pred_logits"]
        mask_pred = F.interpolate(
            outputs["pred_masks"], size=images.tensor.shape[-2:], mode="bilinear", align_corners=False
        )
        results = []
        for b, (inp, image_size) in enumerate(zip(batched_inputs, images.image_sizes)):
            height = inp.get("height", image_size[0])
            width = inp.get("width", image_size[1])
            masks = sem_seg_postprocess(mask_pred[b], image_size, height, width)
            res: dict = {}
            if self.semantic_on:
                res["sem_seg"] = torch.einsum(
                    "qc,qhw->chw", mask_cls[b].softmax(-1)[:, :-1], masks.sigmoid()
                )
            if self.panoptic_on:
                res["panoptic_seg"] = self.panoptic_inference(mask_cls[b], masks)
            if self.instance_on:
                res["instances"] = self.instance_inference(mask_cls[b], masks)
            results.append(res)
        return results

    def instance_inference(self, mask_cls: Tensor, mask_pred: Tensor) -> Instances:
        """Top-k (query, class) pairs, scored by class prob x mean foreground mask prob."""
        num_classes = mask_cls.shape[-1] - 1
        scores = mask_cls.softmax(-1)[:, :-1]  # [Q, K]
        k = min(self.test_topk_per_image, scores.numel())
        top_scores, top_idx = scores.flatten().topk(k, sorted=False)
        labels = top_idx % num_classes
        query = torch.div(top_idx, num_classes, rounding_mode="floor")
        masks = mask_pred[query]
        thing = self.panoptic_inference.is_thing[labels]
        top_scores, labels, masks = top_scores[thing], labels[thing], masks[thing]
        binary = (masks > 0).float()
        prob = masks.sigmoid()
        mask_score = (prob * binary).flatten(1).sum(1) / (binary.flatten(1).sum(1) + 1e-6)
        result = Instances(mask_pred.shape[-2:])
        result.pred_masks = binary
        result.scores = top_scores * mask_score
        result.pred_classes = labels
        return result
