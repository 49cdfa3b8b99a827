"""The ``Hyp2Former`` meta-architecture.

With its hyperbolic parts switched off it is the Mask2Former panoptic baseline: backbone,
pixel decoder, masked-attention decoder, set criterion, and panoptic inference.
"""

from __future__ import annotations

import torch
from detectron2.config import configurable
from detectron2.data import MetadataCatalog
from detectron2.modeling import META_ARCH_REGISTRY, build_backbone, build_sem_seg_head
from detectron2.modeling.backbone import Backbone
from detectron2.structures import BitMasks, ImageList, Instances
from torch import Tensor, nn

from ..config_check import ConfigValueError, check_num_classes, validate_config
from ..data.core.catalog_check import require_metadata
from ..hyperbolic import HyperbolicBranch, build_hyperbolic_branch
from .criterion import SetCriterion
from .inference_copy import InferenceCopy
from .matcher import HungarianMatcher
from .postprocess import PostProcessor

__all__ = ["PRECISIONS", "Hyp2Former", "build_criterion", "run_network"]

# MODEL.PRECISION -> the dtype the network runs in at inference
PRECISIONS = {"float32": torch.float32, "bfloat16": torch.bfloat16}


def _as_float32(x):
    """Every floating tensor of a (nested) dict / list of network outputs in float32."""
    if isinstance(x, Tensor):
        return x.float() if x.is_floating_point() else x
    if isinstance(x, dict):
        return {k: _as_float32(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return type(x)(_as_float32(v) for v in x)
    return x


def run_network(backbone: nn.Module, head: nn.Module, images: Tensor, precision: str = "float32") -> dict:
    """``head(backbone(images))`` for a padded batch ``images [B, 3, H, W]``; with ``precision``
    ``bfloat16`` both run under ``torch.autocast`` and every floating output is cast back to
    float32. The one rule of ``MODEL.PRECISION``, for the model and its exported network."""
    if precision == "float32":
        return head(backbone(images))
    with torch.autocast(device_type=images.device.type, dtype=PRECISIONS[precision]):
        outputs = head(backbone(images))
    return _as_float32(outputs)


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
        postprocess: inference after the network (:class:`~.postprocess.PostProcessor`: known
            selection, unknown mining, cap, merge and outputs).
        num_queries: ``Q``.
        size_divisibility: pad inputs to a multiple of this (``<= 0``: the backbone's).
        pixel_mean, pixel_std: per-channel normalisation (BGR/RGB as the config says).
        deep_supervision: whether aux stages enter the loss.
        hyperbolic: Hyp2Former's hyperbolic branch (``None``: the Mask2Former baseline).
        precision: ``float32``, or ``bfloat16``: at inference the backbone, pixel decoder and
            decoder run under ``torch.autocast`` in bfloat16 and their outputs are cast back to
            float32 (the hyperbolic branch, distances and post-processing stay float32);
            training is left to ``SOLVER.AMP``.
        compile_network: at inference, ``torch.compile`` the backbone and the head on first use
            (the modules themselves and their state dicts are unchanged).
        fold_norms: at inference, run a copy of the backbone whose batch norms are folded
            into the convolutions before them (:mod:`.inference_copy`; rebuilt when the weights
            change).
        channels_last: at inference, run a copy of the backbone in channels-last memory format
            (the same copy; its outputs contiguous again).
    """

    @configurable
    def __init__(
        self,
        *,
        backbone: Backbone,
        sem_seg_head: nn.Module,
        criterion: SetCriterion,
        postprocess: PostProcessor,
        num_queries: int,
        size_divisibility: int,
        pixel_mean: tuple[float, ...],
        pixel_std: tuple[float, ...],
        deep_supervision: bool = True,
        hyperbolic: HyperbolicBranch | None = None,
        precision: str = "float32",
        compile_network: bool = False,
        fold_norms: bool = False,
        channels_last: bool = False,
    ) -> None:
        super().__init__()
        if precision not in PRECISIONS:
            raise ValueError(f"precision {precision!r}: one of {', '.join(PRECISIONS)}")
        self.precision = precision
        self.compile_network = compile_network
        # the compiled forwards and the backbone's inference copy, kept outside the module tree
        # (state_dict keys stay the modules')
        self.__dict__["_compiled"] = None
        self.__dict__["_inference_backbone"] = InferenceCopy(fold_norms, channels_last)
        self.backbone = backbone
        self.sem_seg_head = sem_seg_head
        self.criterion = criterion
        self.postprocess = postprocess
        self.num_queries = num_queries
        self.size_divisibility = (
            size_divisibility if size_divisibility > 0 else backbone.size_divisibility
        )
        self.deep_supervision = deep_supervision
        self.hyperbolic = hyperbolic
        if postprocess.mining.needs_distances and hyperbolic is None:
            raise ValueError("this inference hook needs the hyperbolic branch (MODEL.HYP2FORMER.HYPERBOLIC_ON)")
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
        postprocess = PostProcessor(cfg, hierarchy=None if hyperbolic is None else hyperbolic.hierarchy,
                                    thing_ids=thing_ids, unknown_id=unknown_id)
        return {
            "postprocess": postprocess,
            "backbone": backbone,
            "sem_seg_head": head,
            "hyperbolic": hyperbolic,
            "criterion": build_criterion(cfg, num_classes, extra),
            "num_queries": mf.NUM_OBJECT_QUERIES,
            "size_divisibility": mf.SIZE_DIVISIBILITY,
            "pixel_mean": tuple(cfg.MODEL.PIXEL_MEAN),
            "pixel_std": tuple(cfg.MODEL.PIXEL_STD),
            "deep_supervision": mf.DEEP_SUPERVISION,
            "precision": cfg.MODEL.PRECISION,
            "compile_network": cfg.MODEL.COMPILE,
            "fold_norms": cfg.MODEL.FOLD_NORMS,
            "channels_last": cfg.MODEL.CHANNELS_LAST,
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
        outputs = self.network_outputs(images)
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

    def inference_backbone(self) -> nn.Module:
        """The backbone inference runs: its copy rewritten by ``MODEL.FOLD_NORMS`` /
        ``MODEL.CHANNELS_LAST`` (:class:`~.inference_copy.InferenceCopy`, rebuilt when the weights
        change), or the backbone itself with neither; the export traces the same."""
        return self._inference_backbone.get(self.backbone)

    def network_outputs(self, images: ImageList) -> dict:
        """The decoder's outputs for a preprocessed batch (``pred_logits [B, Q, K+1]``,
        ``pred_masks [B, Q, h, w]``, ``aux_outputs``, and with the hyperbolic branch ``hyp_embed
        [B, Q, D]`` and ``hyp_proxies [P, D]``)."""
        backbone, head = self.backbone, self.sem_seg_head
        if not self.training:
            backbone = self.inference_backbone()
        if self.compile_network and not self.training:
            if self._compiled is None or self._compiled[2] is not backbone:  # a new folded copy: compiled again
                self.__dict__["_compiled"] = (torch.compile(backbone), torch.compile(head), backbone)
            backbone, head, _ = self._compiled
        outputs = run_network(backbone, head, images.tensor, "float32" if self.training else self.precision)
        return outputs if self.hyperbolic is None else self.hyperbolic(outputs)

    def query_distances(self, outputs: dict) -> Tensor | None:
        """``[B, Q, P]`` distances of the query embeddings to the node proxies (``None`` without
        the hyperbolic branch): what the unknown mining ranks queries by."""
        if self.hyperbolic is None:
            return None
        return self.hyperbolic.distances(outputs["hyp_embed"], outputs["hyp_proxies"])

    def inference(self, batched_inputs: list[dict], images: ImageList, outputs: dict) -> list[dict]:
        """Per-image outputs from the decoder's ``outputs``: the post-processing pipeline
        (:class:`~.postprocess.PostProcessor`) at each image's output size (``height`` /
        ``width`` of its input dict, else its size in the batch)."""
        out_sizes = [(inp.get("height", s[0]), inp.get("width", s[1]))
                     for inp, s in zip(batched_inputs, images.image_sizes)]
        return self.postprocess(outputs["pred_logits"], outputs["pred_masks"], self.query_distances(outputs),
                                tuple(images.tensor.shape[-2:]), [tuple(s) for s in images.image_sizes], out_sizes)
