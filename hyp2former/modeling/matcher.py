"""Hungarian matching of queries to ground-truth segments with point-sampled mask costs."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from detectron2.projects.point_rend.point_features import point_sample
from scipy.optimize import linear_sum_assignment
from torch import Tensor, nn

from .point_sampling import rand_points

__all__ = ["HungarianMatcher", "batch_sigmoid_ce_cost", "batch_dice_cost"]


def batch_dice_cost(inputs: Tensor, targets: Tensor) -> Tensor:
    """Pairwise dice cost. ``inputs`` logits ``[N, P]``, ``targets`` ``[M, P]`` -> ``[N, M]``."""
    inputs = inputs.sigmoid()
    numerator = 2 * inputs @ targets.t()
    denominator = inputs.sum(-1)[:, None] + targets.sum(-1)[None, :]
    return 1 - (numerator + 1) / (denominator + 1)


def batch_sigmoid_ce_cost(inputs: Tensor, targets: Tensor) -> Tensor:
    """Pairwise mean sigmoid BCE. ``inputs`` logits ``[N, P]``, ``targets`` ``[M, P]``."""
    p = inputs.shape[1]
    pos = F.binary_cross_entropy_with_logits(inputs, torch.ones_like(inputs), reduction="none")
    neg = F.binary_cross_entropy_with_logits(inputs, torch.zeros_like(inputs), reduction="none")
    return (pos @ targets.t() + neg @ (1 - targets).t()) / p


class HungarianMatcher(nn.Module):
    """One-to-one assignment minimising ``w_cls * C_cls + w_mask * C_bce + w_dice * C_dice``.

    Args:
        cost_class: weight of ``-p(class)``.
        cost_mask: weight of the point-sampled sigmoid BCE.
        cost_dice: weight of the point-sampled dice cost.
        num_points: points sampled uniformly at random (shared by predictions and targets).
    """

    def __init__(
        self, cost_class: float = 1.0, cost_mask: float = 1.0, cost_dice: float = 1.0,
        num_points: int = 0,
    ) -> None:
        super().__init__()
        if cost_class == 0 and cost_mask == 0 and cost_dice == 0:
            raise ValueError("all matching costs are 0")
        if num_points < 1:
            raise ValueError(f"num_points must be >= 1, got {num_points}")
        self.cost_class, self.cost_mask, self.cost_dice = cost_class, cost_mask, cost_dice
        self.num_points = num_points

    @torch.no_grad()
    def cost_matrices(self, outputs: dict, targets: list[dict],
                      generators: list[torch.Generator | None] | None = None) -> list[Tensor]:
        """Cost ``[Q, M_b]`` for every image (float32, on CPU); image ``b``'s points come from
        ``generators[b]`` (``None``, or no list: the global random stream)."""
        logits, masks = outputs["pred_logits"], outputs["pred_masks"]
        costs = []
        for b, tgt in enumerate(targets):
            labels = tgt["labels"]
            if labels.numel() == 0:
                costs.append(torch.zeros(logits.shape[1], 0))
                continue
            prob = logits[b].float().softmax(-1)  # [Q, K+1]
            c_cls = -prob[:, labels]
            out_mask = masks[b][:, None].float()  # [Q, 1, H, W]
            tgt_mask = tgt["masks"][:, None].to(out_mask)  # [M, 1, H', W']
            coords = rand_points(1, self.num_points, generators[b] if generators else None, out_mask.device)
            tgt_pts = point_sample(tgt_mask, coords.expand(tgt_mask.shape[0], -1, -1),
                                   align_corners=False).squeeze(1)
            out_pts = point_sample(out_mask, coords.expand(out_mask.shape[0], -1, -1),
                                   align_corners=False).squeeze(1)
            c = (
                self.cost_class * c_cls
                + self.cost_mask * batch_sigmoid_ce_cost(out_pts, tgt_pts)
                + self.cost_dice * batch_dice_cost(out_pts, tgt_pts)
            )
            costs.append(c.cpu())
        return costs

    @torch.no_grad()
    def forward(self, outputs: dict, targets: list[dict],
                generators: list[torch.Generator | None] | None = None) -> list[tuple[Tensor, Tensor]]:
        """
        Args:
            outputs: ``pred_logits [B, Q, K+1]``, ``pred_masks [B, Q, H, W]`` (logits).
            targets: per image ``labels [M]`` (long) and ``masks [M, H', W']`` (0/1).
            generators: per image, the generator of its random points (see ``point_sampling``).

        Returns:
            Per image ``(query_idx [n], target_idx [n])`` (long), ``n = min(Q, M)``.
        """
        result = []
        # The costs in fp32 whatever the training precision (an fp32 island under autocast).
        with torch.autocast(device_type=outputs["pred_logits"].device.type, enabled=False):
            costs = self.cost_matrices(outputs, targets, generators)
        for c in costs:
            if not torch.isfinite(c).all():
                raise FloatingPointError("non-finite matching cost (NaN/inf predictions)")
            rows, cols = linear_sum_assignment(c.numpy())
            result.append(
                (torch.as_tensor(rows, dtype=torch.long), torch.as_tensor(cols, dtype=torch.long))
            )
        return result
