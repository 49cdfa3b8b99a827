"""The backbone's inference copy: its batch norms folded into the convolutions before them
(``MODEL.FOLD_NORMS``) and its convolutions run in channels-last memory format
(``MODEL.CHANNELS_LAST``).

At inference a batch norm after a convolution (:class:`detectron2.layers.FrozenBatchNorm2d`, or
``nn.BatchNorm2d`` with running statistics, which inference uses) is an affine map per output
channel, ``y = s · conv(x) + t`` with ``s = γ / sqrt(var + ε)`` and ``t = β − mean · s``; the same
``y`` is ``conv'(x)`` with the weights ``s · W`` and the bias ``s · b + t``, which saves the norm's
pass over every activation. Two layouts are folded: detectron2's ``Conv2d`` with the norm as its
``norm`` (the ResNet backbones) and a convolution followed by the norm in an ``nn.Sequential``
(torchvision's MobileNetV2 blocks, after ``convert_frozen_batchnorm``).

Channels-last: oneDNN's convolutions on CPU may run faster on NHWC tensors; the copy's weights
and its input are laid out so, and its outputs are made contiguous (NCHW) again for the pixel
decoder (:class:`ChannelsLast`).

:class:`InferenceCopy` keeps the rewritten deep copy of a module for inference and builds it again
when any of the module's parameters or buffers has changed since (a checkpoint loaded, a training
step): the module itself, its state dict and its training are untouched. The outputs equal the
original's within float round-off (``tests/test_inference_speedups.py``).
"""

from __future__ import annotations

import copy

import torch
from detectron2.layers import FrozenBatchNorm2d
from torch import nn

__all__ = ["ChannelsLast", "InferenceCopy", "fold_batchnorm"]


def _foldable(norm: object) -> bool:
    """A batch norm that inference applies as a fixed affine map per channel."""
    return isinstance(norm, FrozenBatchNorm2d) or (
        isinstance(norm, nn.BatchNorm2d) and norm.running_mean is not None and norm.running_var is not None)


def _fold_into(conv: nn.Conv2d, norm: FrozenBatchNorm2d | nn.BatchNorm2d) -> None:
    """``conv``'s weights and bias made ``norm ∘ conv`` at inference (in place, under no_grad)."""
    with torch.no_grad():
        gamma = norm.weight if norm.weight is not None else torch.ones_like(norm.running_var)
        beta = norm.bias if norm.bias is not None else torch.zeros_like(norm.running_mean)
        scale = gamma * (norm.running_var + norm.eps).rsqrt()  # [C_out]
        shift = beta - norm.running_mean * scale
        bias = shift if conv.bias is None else conv.bias * scale + shift
        conv.weight.mul_(scale.reshape(-1, *([1] * (conv.weight.dim() - 1))))
        conv.bias = nn.Parameter(bias, requires_grad=False)


def fold_batchnorm(module: nn.Module) -> tuple[nn.Module, int]:
    """A deep copy of ``module`` (in eval mode) with every batch norm that follows a convolution
    folded into it (:func:`_foldable`), and the number folded. Other norms are left as they are."""
    folded = copy.deepcopy(module).eval()
    count = 0
    for m in folded.modules():
        if isinstance(m, nn.Conv2d) and _foldable(getattr(m, "norm", None)):
            _fold_into(m, m.norm)
            m.norm = None  # detectron2's Conv2d skips a norm of None
            count += 1
        if isinstance(m, nn.Sequential):
            children = list(m.named_children())
            for (_, conv), (name, norm) in zip(children, children[1:]):
                if isinstance(conv, nn.Conv2d) and _foldable(norm):
                    _fold_into(conv, norm)
                    setattr(m, name, nn.Identity())
                    count += 1
    return folded, count


class ChannelsLast(nn.Module):
    """``module`` run on its input in channels-last memory format (its weights converted once);
    its outputs (a dict of feature maps ``[B, C, H, W]``) returned contiguous."""

    def __init__(self, module: nn.Module) -> None:
        super().__init__()
        self.module = module.to(memory_format=torch.channels_last)

    def forward(self, x: torch.Tensor) -> dict:
        out = self.module(x.contiguous(memory_format=torch.channels_last))
        return {k: v.contiguous() for k, v in out.items()}


class InferenceCopy:
    """The inference copy of a module, rewritten as asked (``fold``: :func:`fold_batchnorm`;
    ``channels_last``: :class:`ChannelsLast`), built on first use and again whenever one of the
    module's tensors has been written since (their in-place version counters, which
    ``load_state_dict`` and optimiser steps advance, are the key)."""

    def __init__(self, fold: bool = False, channels_last: bool = False) -> None:
        self.fold, self.channels_last = fold, channels_last
        self._key: tuple | None = None
        self._copy: nn.Module | None = None
        self.folded = 0  # norms folded in the current copy

    @property
    def active(self) -> bool:
        return self.fold or self.channels_last

    @staticmethod
    def _versions(module: nn.Module) -> tuple:
        return tuple((id(t), t._version) for t in (*module.parameters(), *module.buffers()))

    def get(self, module: nn.Module) -> nn.Module:
        """``module`` itself when no rewrite is on; else its current inference copy."""
        if not self.active:
            return module
        key = self._versions(module)
        if self._copy is None or key != self._key:
            if self.fold:
                copied, self.folded = fold_batchnorm(module)
            else:
                copied = copy.deepcopy(module).eval()
            self._copy = ChannelsLast(copied) if self.channels_last else copied
            self._key = key
        return self._copy
