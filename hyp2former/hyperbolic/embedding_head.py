"""Hyperbolic embedding heads: decoder query embeddings -> points on the Lorentz manifold."""

from __future__ import annotations

import math

import torch
from detectron2.utils.registry import Registry
from torch import Tensor, nn

from ..param_tags import tag_param_group
from .lorentz import exp_map0
from .proxies import HYPERBOLIC_PARAM_GROUP

__all__ = ["HYP2FORMER_EMBEDDING_HEAD_REGISTRY", "LorentzEmbeddingHead", "Curvature", "MAX_LOG_SCALE",
           "curvature_problem"]

HYP2FORMER_EMBEDDING_HEAD_REGISTRY = Registry("HYP2FORMER_EMBEDDING_HEAD")
HYP2FORMER_EMBEDDING_HEAD_REGISTRY.__doc__ = """
Embedding heads. A registered class is called as ``cls(in_dim=..., dim=..., projection=...,
learn_scale=...)`` and maps normalised query embeddings ``[..., hidden_dim]`` plus a curvature
``c`` to space components ``[..., D]`` on the manifold: ``head(x, c)``.
"""

MAX_LOG_SCALE = 0.0  # the learnable scale α is clamped to <= 1


def curvature_problem(c: float, learnable: bool) -> str | None:
    """What ``c`` must be and is not (``"must be " + answer``), or ``None``: the one place of
    this rule (:class:`Curvature` raises it, ``config_check`` reports it under the config key)."""
    if c < 0:
        return f">= 0 (the space's curvature is -c), got {c}"
    if learnable and c == 0:
        return "> 0 when it is learnable (it learns log c; c = 0 is the fixed Euclidean limit)"
    return None


class Curvature(nn.Module):
    """Curvature ``c`` of the space (curvature ``-c``): fixed, or learnable as ``log c``."""

    def __init__(self, c: float, learnable: bool = False) -> None:
        super().__init__()
        problem = curvature_problem(c, learnable)
        if problem:
            raise ValueError(f"the curvature c must be {problem}")
        self.learnable = learnable
        self.value = float(c)
        if learnable:
            self.log_c = nn.Parameter(torch.tensor(math.log(c)))
            tag_param_group(self.log_c, HYPERBOLIC_PARAM_GROUP)

    def forward(self) -> float | Tensor:
        """The curvature: a Python float when fixed (no device sync), else a scalar tensor."""
        return self.log_c.exp() if self.learnable else self.value


@HYP2FORMER_EMBEDDING_HEAD_REGISTRY.register()
class LorentzEmbeddingHead(nn.Module):
    """Bias-free projection (or identity) -> optional learnable scale -> ``exp_map0``.

    Args:
        in_dim: width of the decoder embedding (``hidden_dim``).
        dim: ``D`` of the hyperbolic embedding (must equal ``in_dim`` for ``identity``).
        projection: ``"linear"`` or ``"identity"``.
        learn_scale: learn ``α`` (stored as ``log α``, initialised to ``1/sqrt(D)``, ``α <= 1``).
    """

    def __init__(self, *, in_dim: int, dim: int, projection: str = "linear", learn_scale: bool = True) -> None:
        super().__init__()
        if projection not in ("linear", "identity"):
            raise ValueError(f"MODEL.HYP2FORMER.EMBED_HEAD.PROJECTION must be linear or identity, got {projection!r}")
        if projection == "identity" and dim != in_dim:
            raise ValueError(f"identity projection needs EMBED_HEAD.DIM == hidden_dim ({in_dim}), got {dim}")
        self.proj = nn.Linear(in_dim, dim, bias=False) if projection == "linear" else nn.Identity()
        self.dim = dim
        self.learn_scale = learn_scale
        init = math.log(1.0 / math.sqrt(dim))
        if learn_scale:
            self.log_scale = nn.Parameter(torch.tensor(init))
            tag_param_group(self.log_scale, HYPERBOLIC_PARAM_GROUP)
        else:
            self.register_buffer("log_scale", torch.tensor(init), persistent=False)

    def forward(self, x: Tensor, c: float | Tensor) -> Tensor:
        """``x``: ``[..., in_dim]`` -> ``[..., D]`` space components (float32)."""
        with torch.autocast(device_type=x.device.type, enabled=False):
            v = self.proj(x.float()) * self.log_scale.clamp(max=MAX_LOG_SCALE).exp()
            return exp_map0(v, c)
