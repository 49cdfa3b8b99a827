"""Set criterion: Hungarian matching, then CE + point-sampled BCE + dice, at every stage.

Normalisation over processes: the mask losses divide by the number of GT masks and the CE by
the sum of its class weights, both summed over all ranks and divided by the world size (each
rank's loss is ``W ×`` its share, and ``DistributedDataParallel`` averages the gradients), so
``W`` processes train as one process on the union of their batches. The random points come
from per-sample generators when the targets carry seeds (``point_sampling``).

Extra per-stage losses (Hyp2Former's ``L_hyp``) plug in through ``extra_losses``: callables
``f(stage_outputs, targets, indices, num_masks) -> dict[str, Tensor]`` whose keys must appear in
``weight_dict``. They see the same matching as the built-in losses. An extra loss that also has
``stages_forward(stages, targets, indices_per_stage, num_masks) -> list[dict] | None`` is called
once for all stages after they are matched (fewer, larger operations; ``None``: per stage after all).
"""

from __future__ import annotations

from typing import Callable

import torch
import torch.nn.functional as F
from detectron2.projects.point_rend.point_features import point_sample
from torch import Tensor, nn

from ..distributed import world_size
from .matcher import HungarianMatcher
from .point_sampling import loss_stream, matcher_stream, point_generators, uncertain_point_coords

__all__ = ["SetCriterion", "dice_loss", "sigmoid_ce_loss", "calculate_uncertainty"]

ExtraLoss = Callable[[dict, list, list, float], dict]


def dice_loss(inputs: Tensor, targets: Tensor, num_masks: float) -> Tensor:
    """Dice loss summed over masks / ``num_masks``. ``inputs`` logits ``[N, P]``."""
    inputs = inputs.sigmoid()
    numerator = 2 * (inputs * targets).sum(-1)
    denominator = inputs.sum(-1) + targets.sum(-1)
    return (1 - (numerator + 1) / (denominator + 1)).sum() / num_masks


def sigmoid_ce_loss(inputs: Tensor, targets: Tensor, num_masks: float) -> Tensor:
    """Per-point BCE averaged over points, summed over masks / ``num_masks``."""
    loss = F.binary_cross_entropy_with_logits(inputs, targets, reduction="none")
    return loss.mean(1).sum() / num_masks


def calculate_uncertainty(logits: Tensor) -> Tensor:
    """``[R, 1, ...]`` logits -> uncertainty ``-|logit|`` (highest at the decision boundary)."""
    return -logits.abs()


def _src_perm(indices: list[tuple[Tensor, Tensor]]) -> tuple[Tensor, Tensor]:
    batch = torch.cat([torch.full_like(src, i) for i, (src, _) in enumerate(indices)])
    src = torch.cat([src for src, _ in indices])
    return batch, src


class SetCriterion(nn.Module):
    """Mask2Former's losses.

    Args:
        num_classes: ``K`` (the no-object class is index ``K``).
        matcher: the assignment module.
        weight_dict: loss name -> weight, including the ``_i`` copies for aux stages.
        eos_coef: CE weight of the no-object class.
        num_points, oversample_ratio, importance_sample_ratio: uncertainty point sampling.
        extra_losses: more per-stage losses (see module docstring).
    """

    def __init__(
        self,
        num_classes: int,
        matcher: HungarianMatcher,
        weight_dict: dict[str, float],
        eos_coef: float,
        num_points: int,
        oversample_ratio: float,
        importance_sample_ratio: float,
        extra_losses: dict[str, ExtraLoss] | None = None,
    ) -> None:
        super().__init__()
        if not 0.0 <= importance_sample_ratio <= 1.0:
            raise ValueError(f"importance_sample_ratio must be in [0, 1], got {importance_sample_ratio}")
        if oversample_ratio < 1.0:
            raise ValueError(f"oversample_ratio must be >= 1, got {oversample_ratio}")
        self.num_classes = num_classes
        self.matcher = matcher
        self.weight_dict = weight_dict
        self.num_points = num_points
        self.oversample_ratio = oversample_ratio
        self.importance_sample_ratio = importance_sample_ratio
        extra = dict(extra_losses or {})
        # Loss modules are submodules (their buffers follow the model's device); plain callables too.
        self.extra_loss_modules = nn.ModuleDict({k: v for k, v in extra.items() if isinstance(v, nn.Module)})
        self._extra_callables = {k: v for k, v in extra.items() if not isinstance(v, nn.Module)}
        self._extra_order = list(extra)
        empty_weight = torch.ones(num_classes + 1)
        empty_weight[-1] = eos_coef
        self.register_buffer("empty_weight", empty_weight)

    def loss_labels(self, outputs: dict, targets: list[dict], indices, num_masks: float,
                    ce_norm: float | None = None) -> dict:
        """Weighted CE ``Σ w·nll / ce_norm`` (``ce_norm`` None: this batch's weight sum, i.e. the mean)."""
        logits = outputs["pred_logits"].float()  # [B, Q, K+1]
        target_classes = torch.full(
            logits.shape[:2], self.num_classes, dtype=torch.long, device=logits.device
        )
        batch, src = _src_perm(indices)
        matched = torch.cat([t["labels"][j] for t, (_, j) in zip(targets, indices)])
        target_classes[batch, src] = matched.to(logits.device)
        if ce_norm is None:
            return {"loss_ce": F.cross_entropy(logits.transpose(1, 2), target_classes, self.empty_weight)}
        loss = F.cross_entropy(logits.transpose(1, 2), target_classes, self.empty_weight, reduction="sum")
        return {"loss_ce": loss / ce_norm}

    def ce_weight_sum(self, num_queries: int, targets: list[dict]) -> float:
        """The CE's weight sum over this batch: matched queries weigh 1, the others ``eos_coef``."""
        matched = sum(min(num_queries, len(t["labels"])) for t in targets)
        eos = float(self.empty_weight[-1])
        return matched + eos * (len(targets) * num_queries - matched)

    def loss_masks(self, outputs: dict, targets: list[dict], indices, num_masks: float,
                   generators: list[torch.Generator | None] | None = None) -> dict:
        batch, src = _src_perm(indices)
        src_masks = outputs["pred_masks"][batch, src]  # [N, H, W]
        if src_masks.shape[0] == 0:
            zero = outputs["pred_masks"].sum() * 0.0
            return {"loss_mask": zero, "loss_dice": zero}
        tgt_masks = torch.cat([t["masks"][j] for t, (_, j) in zip(targets, indices)])
        src_masks = src_masks[:, None].float()
        tgt_masks = tgt_masks[:, None].to(src_masks)
        counts = [len(src) for src, _ in indices]
        with torch.no_grad():
            coords = uncertain_point_coords(
                src_masks, calculate_uncertainty, self.num_points, self.oversample_ratio,
                self.importance_sample_ratio, counts, generators,
            )
            tgt_pts = point_sample(tgt_masks, coords, align_corners=False).squeeze(1)
        src_pts = point_sample(src_masks, coords, align_corners=False).squeeze(1)
        return {
            "loss_mask": sigmoid_ce_loss(src_pts, tgt_pts, num_masks),
            "loss_dice": dice_loss(src_pts, tgt_pts, num_masks),
        }

    def _extra(self, name: str):
        return self.extra_loss_modules[name] if name in self.extra_loss_modules else self._extra_callables[name]

    def _stage_losses(self, stage: dict, targets: list[dict], num_masks: float, ce_norm: float,
                      stage_index: int, skip: frozenset = frozenset()) -> tuple[dict, list]:
        """The built-in losses and the per-stage extra losses (but those in ``skip``) of one
        stage, and its matching."""
        device = stage["pred_masks"].device
        indices = self.matcher(stage, targets, point_generators(targets, matcher_stream(stage_index), device))
        losses = {}
        losses.update(self.loss_labels(stage, targets, indices, num_masks, ce_norm))
        losses.update(self.loss_masks(stage, targets, indices, num_masks,
                                      point_generators(targets, loss_stream(stage_index), device)))
        for name in self._extra_order:
            if name not in skip:
                losses.update(self._extra(name)(stage, targets, indices, num_masks))
        return losses, indices

    def forward(self, outputs: dict, targets: list[dict]) -> dict[str, Tensor]:
        """
        Args:
            outputs: the decoder's dict (``pred_logits``, ``pred_masks``, ``aux_outputs``…).
            targets: per image ``labels [M]`` and ``masks [M, H, W]``.

        Returns:
            Unweighted losses; aux stage ``i`` has keys suffixed ``_i``.
        """
        w = world_size()
        norms = torch.tensor([float(sum(len(t["labels"]) for t in targets)),
                              self.ce_weight_sum(outputs["pred_logits"].shape[1], targets)],
                             dtype=torch.float64, device=outputs["pred_logits"].device)
        if w > 1:
            torch.distributed.all_reduce(norms)  # one call for both normalisers
        num_masks = max(float(norms[0]) / w, 1.0)
        ce_norm = float(norms[1]) / w
        final = {k: v for k, v in outputs.items() if k != "aux_outputs"}
        stages = [final, *outputs.get("aux_outputs", [])]
        batched = frozenset(n for n in self._extra_order if hasattr(self._extra(n), "stages_forward"))
        suffix = [""] + [f"_{i}" for i in range(len(stages) - 1)]
        # Losses (point sampling, BCE, dice, CE, L_hyp) in fp32 whatever the training precision.
        with torch.autocast(device_type=outputs["pred_logits"].device.type, enabled=False):
            losses, all_indices = {}, []
            for i, stage in enumerate(stages):
                stage_losses, indices = self._stage_losses(stage, targets, num_masks, ce_norm, i, batched)
                losses.update({f"{k}{suffix[i]}": v for k, v in stage_losses.items()})
                all_indices.append(indices)
            for name in (n for n in self._extra_order if n in batched):
                fn = self._extra(name)
                per_stage = fn.stages_forward(stages, targets, all_indices, num_masks)
                if per_stage is None:  # the loss cannot batch these stages: one call each
                    per_stage = [fn(st, targets, ind, num_masks) for st, ind in zip(stages, all_indices)]
                for i, stage_losses in enumerate(per_stage):
                    losses.update({f"{k}{suffix[i]}": v for k, v in stage_losses.items()})
        return losses
