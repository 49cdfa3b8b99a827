"""Optimizer builder: AdamW/SGD with Mask2Former's parameter groups and full-model clipping.

Parameter groups, decided per parameter (never by matching name substrings):

* backbone parameters: ``lr * SOLVER.BACKBONE_MULTIPLIER``;
* normalisation layers: ``SOLVER.WEIGHT_DECAY_NORM``; ``nn.Embedding``: ``WEIGHT_DECAY_EMBED``;
* *tagged* parameters (:func:`hyp2former.param_tags.tag_param_group`), e.g. Hyp2Former's proxies and curvature:
  the overrides registered for their tag in ``extra_groups`` (``lr_mult``, ``weight_decay``).
"""

from __future__ import annotations

import itertools
import logging
from typing import Any

import torch
from torch import nn

from .hyperbolic.proxies import HYPERBOLIC_PARAM_GROUP
from .param_tags import param_group_tag, tag_param_group

__all__ = ["build_optimizer", "tag_param_group", "param_groups"]

logger = logging.getLogger(__name__)

_NORMS = (
    nn.BatchNorm1d, nn.BatchNorm2d, nn.BatchNorm3d, nn.SyncBatchNorm, nn.GroupNorm,
    nn.InstanceNorm1d, nn.InstanceNorm2d, nn.InstanceNorm3d, nn.LayerNorm, nn.LocalResponseNorm,
)
def param_groups(
    model: nn.Module,
    base_lr: float,
    weight_decay: float,
    weight_decay_norm: float = 0.0,
    weight_decay_embed: float = 0.0,
    backbone_multiplier: float = 1.0,
    extra_groups: dict[str, dict[str, float]] | None = None,
) -> list[dict[str, Any]]:
    """One optimizer group per parameter with its ``lr`` and ``weight_decay``.

    Raises:
        KeyError: a parameter is tagged with a group missing from ``extra_groups``.
    """
    from detectron2.layers import FrozenBatchNorm2d

    extra_groups = extra_groups or {}
    groups, seen = [], set()
    for mod_name, module in model.named_modules():
        for p_name, p in module.named_parameters(recurse=False):
            if not p.requires_grad or id(p) in seen:
                continue
            seen.add(id(p))
            lr, wd = base_lr, weight_decay
            if mod_name == "backbone" or mod_name.startswith("backbone."):
                lr = base_lr * backbone_multiplier
            if isinstance(module, _NORMS + (FrozenBatchNorm2d,)):
                wd = weight_decay_norm
            elif isinstance(module, nn.Embedding):
                wd = weight_decay_embed
            tag = param_group_tag(p)
            if tag is not None:
                if tag not in extra_groups:
                    raise KeyError(f"parameter {mod_name}.{p_name} is tagged {tag!r}, not in {sorted(extra_groups)}")
                over = extra_groups[tag]
                lr = base_lr * over.get("lr_mult", 1.0)
                wd = over.get("weight_decay", wd)
            groups.append({"params": [p], "lr": lr, "weight_decay": wd, "name": f"{mod_name}.{p_name}"})
    return groups


def _with_full_model_clipping(optim_cls: type, max_norm: float) -> type:
    class FullModelGradientClipping(optim_cls):  # type: ignore[misc, valid-type]
        def step(self, closure=None):
            params = itertools.chain(*[g["params"] for g in self.param_groups])
            torch.nn.utils.clip_grad_norm_(params, max_norm)
            return super().step(closure=closure)

    FullModelGradientClipping.__name__ = optim_cls.__name__ + "WithFullModelGradientClipping"
    return FullModelGradientClipping


def build_optimizer(cfg, model: nn.Module, extra_groups: dict[str, dict[str, float]] | None = None):
    """Optimizer from ``SOLVER.*`` (``OPTIMIZER``, ``BASE_LR``, ``WEIGHT_DECAY*``,
    ``BACKBONE_MULTIPLIER``, ``CLIP_GRADIENTS``) and ``MODEL.HYP2FORMER.PARAM_GROUP`` (the
    hyperbolic group: proxies, embedding scale, curvature)."""
    from detectron2.solver.build import maybe_add_gradient_clipping

    s = cfg.SOLVER
    if extra_groups is None:
        pg = cfg.MODEL.HYP2FORMER.PARAM_GROUP
        extra_groups = {HYPERBOLIC_PARAM_GROUP: {"lr_mult": pg.LR_MULTIPLIER, "weight_decay": pg.WEIGHT_DECAY}}
    if s.BASE_LR <= 0:
        raise ValueError(f"SOLVER.BASE_LR must be > 0, got {s.BASE_LR}")
    groups = param_groups(
        model, s.BASE_LR, s.WEIGHT_DECAY, s.WEIGHT_DECAY_NORM, s.WEIGHT_DECAY_EMBED,
        s.BACKBONE_MULTIPLIER, extra_groups,
    )
    name = s.OPTIMIZER.upper()
    if name == "ADAMW":
        cls, kw = torch.optim.AdamW, {}
    elif name == "SGD":
        cls, kw = torch.optim.SGD, {"momentum": s.MOMENTUM}
    else:
        raise ValueError(f"SOLVER.OPTIMIZER must be ADAMW or SGD, got {s.OPTIMIZER!r}")
    clip = s.CLIP_GRADIENTS
    if clip.ENABLED and clip.CLIP_TYPE == "full_model":
        cls = _with_full_model_clipping(cls, clip.CLIP_VALUE)
        optimizer = cls(groups, s.BASE_LR, **kw)
    else:
        optimizer = maybe_add_gradient_clipping(cfg, cls)(groups, s.BASE_LR, **kw)
    logger.info("optimizer %s with %d parameter groups", type(optimizer).__name__, len(groups))
    return optimizer
