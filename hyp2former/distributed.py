"""Differentiable collectives that work on every backend (gloo on CPU processes, NCCL on GPUs).

What makes a multi-process step equal to a one-process step on the union of the ranks'
batches, where a quantity is not a per-sample sum:

* :func:`all_reduce_sum` — a sum over ranks whose backward also sums over ranks (synchronised
  batch-norm statistics).
* :func:`all_gather_rows` — the rows of every rank (any row count per rank), in rank order,
  with gradients flowing back to the rank that owns each row (the batch-wide terms of
  ``L_hyp``: a log-sum-exp over the whole batch).

Both are identities in a single process (or without an initialised process group).

Gradient convention: ``DistributedDataParallel`` averages gradients over the ``W`` ranks, so
a loss that every rank computes on the gathered batch (the same value on every rank) must send
back the *sum* of the ranks' gradients to each row's owner; the average of the ranks' parameter
gradients is then the one-process gradient.
"""

from __future__ import annotations

import torch
import torch.distributed as dist
from torch import Tensor

__all__ = ["world_size", "all_reduce_sum", "all_gather_rows"]


def world_size() -> int:
    """Number of processes of the default group (1 without one)."""
    return dist.get_world_size() if dist.is_available() and dist.is_initialized() else 1


class _AllReduceSum(torch.autograd.Function):
    @staticmethod
    def forward(ctx, x: Tensor) -> Tensor:
        out = x.contiguous().clone()
        dist.all_reduce(out, op=dist.ReduceOp.SUM)
        return out

    @staticmethod
    def backward(ctx, grad: Tensor) -> Tensor:
        out = grad.contiguous().clone()
        dist.all_reduce(out, op=dist.ReduceOp.SUM)
        return out


def all_reduce_sum(x: Tensor) -> Tensor:
    """``Σ_r x_r`` over ranks (any shape); backward sums the ranks' gradients too."""
    if world_size() == 1:
        return x
    return _AllReduceSum.apply(x)


def _gather_padded(x: Tensor, counts: list[int]) -> Tensor:
    pad = max(counts)
    buf = x.new_zeros((pad, *x.shape[1:]))
    buf[: x.shape[0]] = x
    parts = [torch.empty_like(buf) for _ in range(len(counts))]
    dist.all_gather(parts, buf.contiguous())
    return torch.cat([p[:n] for p, n in zip(parts, counts)])


class _AllGatherRows(torch.autograd.Function):
    @staticmethod
    def forward(ctx, x: Tensor, counts: list[int]) -> Tensor:
        ctx.counts, ctx.rank = counts, dist.get_rank()
        return _gather_padded(x.detach(), counts)

    @staticmethod
    def backward(ctx, grad: Tensor):
        total = grad.contiguous().clone()
        dist.all_reduce(total, op=dist.ReduceOp.SUM)  # every rank's gradient of its copy of the loss
        start = sum(ctx.counts[: ctx.rank])
        return total[start: start + ctx.counts[ctx.rank]], None


def all_gather_rows(x: Tensor) -> Tensor:
    """Concatenate ``x`` ``[N_r, ...]`` of every rank in rank order -> ``[Σ N_r, ...]``.

    Differentiable (see the module docstring for the gradient convention); integer tensors are
    gathered too (no gradient). The row counts may differ between ranks; the other dimensions,
    the dtype and the device must agree.
    """
    if world_size() == 1:
        return x
    n = torch.tensor([x.shape[0]], device=x.device, dtype=torch.long)
    counts_t = [torch.empty_like(n) for _ in range(dist.get_world_size())]
    dist.all_gather(counts_t, n)
    counts = [int(c.item()) for c in counts_t]
    if x.requires_grad:
        return _AllGatherRows.apply(x, counts)
    return _gather_padded(x, counts)
