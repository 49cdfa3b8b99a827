"""Batch normalisation with statistics over every process, on CPU (gloo) as on GPU (NCCL).

``torch.nn.SyncBatchNorm`` refuses CPU tensors, so a CPU user training with several processes
would get per-process statistics, and a different model from one process on the same global
batch. :class:`SyncBatchNorm2d` computes the batch mean and variance over the union of the
ranks' batches (two passes, count-weighted, so the ranks' batch sizes may differ), with the
gradient through the statistics summed over ranks; in one process, or in eval mode, it is
``BatchNorm2d``. ``MODEL.MOBILENET_V2.NORM: SyncBN`` builds it.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from ..distributed import all_reduce_sum, world_size

__all__ = ["SyncBatchNorm2d", "convert_sync_batchnorm"]


class SyncBatchNorm2d(nn.BatchNorm2d):
    """``BatchNorm2d`` whose training statistics span all processes. Input ``[N, C, H, W]``."""

    def forward(self, x: Tensor) -> Tensor:
        if not self.training or world_size() == 1:
            return super().forward(x)
        self._check_input_dim(x)
        xf = x.float() if x.dtype in (torch.float16, torch.bfloat16) else x  # fp32 statistics under autocast
        c = xf.shape[1]
        count = torch.tensor([xf.numel() / c], dtype=xf.dtype, device=xf.device)
        total = all_reduce_sum(torch.cat([xf.sum((0, 2, 3)), count]))
        n = total[-1]
        mean = total[:c] / n
        centred = xf - mean[None, :, None, None]
        var = all_reduce_sum((centred * centred).sum((0, 2, 3))) / n
        y = centred * torch.rsqrt(var + self.eps)[None, :, None, None]
        if self.affine:
            y = y * self.weight[None, :, None, None] + self.bias[None, :, None, None]
        if self.track_running_stats:
            with torch.no_grad():
                self.num_batches_tracked.add_(1)
                m = self.momentum if self.momentum is not None else 1.0 / float(self.num_batches_tracked)
                unbiased = var * (n / (n - 1).clamp_min(1))
                self.running_mean.mul_(1 - m).add_(mean.to(self.running_mean), alpha=m)
                self.running_var.mul_(1 - m).add_(unbiased.to(self.running_var), alpha=m)
        return y.to(x.dtype)


def convert_sync_batchnorm(module: nn.Module) -> nn.Module:
    """Replace every ``BatchNorm2d`` under ``module`` by :class:`SyncBatchNorm2d` (same state)."""
    if isinstance(module, nn.BatchNorm2d) and not isinstance(module, SyncBatchNorm2d):
        new = SyncBatchNorm2d(module.num_features, module.eps, module.momentum, module.affine,
                              module.track_running_stats)
        new.load_state_dict(module.state_dict())
        new.train(module.training)
        for p_new, p_old in zip(new.parameters(), module.parameters()):
            p_new.requires_grad_(p_old.requires_grad)
        return new
    for name, child in module.named_children():
        setattr(module, name, convert_sync_batchnorm(child))
    return module

