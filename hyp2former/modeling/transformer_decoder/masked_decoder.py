"""Masked-attention transformer decoder (Mask2Former's decoder design).

Each layer attends to one of three pixel-decoder scales in round-robin order, with cross
attention restricted to the foreground of the mask predicted by the previous stage, then
self-attention and an FFN. A prediction (class logits and mask logits) is made on the
learnable queries and after every layer: ``num_layers + 1`` stages for deep supervision.

Every stage also returns the normalised query embedding ``[B, Q, D]`` that feeds both the
class and the mask head: Hyp2Former's hyperbolic embedding head attaches there.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from detectron2.config import configurable
from detectron2.layers import Conv2d
from detectron2.utils.registry import Registry
from torch import Tensor, nn

from ..position_encoding import PositionEmbeddingSine

__all__ = [
    "HYP2FORMER_TRANSFORMER_DECODER_REGISTRY",
    "H2FMaskedTransformerDecoder",
    "build_transformer_decoder",
]

HYP2FORMER_TRANSFORMER_DECODER_REGISTRY = Registry("HYP2FORMER_TRANSFORMER_DECODER")
HYP2FORMER_TRANSFORMER_DECODER_REGISTRY.__doc__ = """
Transformer decoders of Hyp2Former. A registered class is called as
``cls(cfg, in_channels, mask_classification=True)`` and its ``forward(x, mask_features)``
(``x``: list of 3 tensors ``[B, C, h_i, w_i]``; ``mask_features`` ``[B, E, H, W]``) must return
a dict with ``pred_logits [B, Q, K+1]``, ``pred_masks [B, Q, H, W]``, ``query_embed [B, Q, D]``
and ``aux_outputs``: a list with the same keys for every earlier stage.
"""


def build_transformer_decoder(cfg, in_channels: int, mask_classification: bool = True) -> nn.Module:
    name = cfg.MODEL.MASK_FORMER.TRANSFORMER_DECODER_NAME
    return HYP2FORMER_TRANSFORMER_DECODER_REGISTRY.get(name)(cfg, in_channels, mask_classification)


class _Residual(nn.Module):
    """Shared residual wrapper: optional pre-norm, dropout on the branch, post-norm otherwise."""

    def __init__(self, d_model: int, dropout: float, pre_norm: bool) -> None:
        super().__init__()
        self.norm = nn.LayerNorm(d_model)
        self.dropout = nn.Dropout(dropout)
        self.pre_norm = pre_norm

    def _xavier_init(self) -> None:
        for p in self.parameters():
            if p.dim() > 1:
                nn.init.xavier_uniform_(p)

    def _branch_input(self, tgt: Tensor) -> Tensor:
        return self.norm(tgt) if self.pre_norm else tgt

    def _add(self, tgt: Tensor, branch: Tensor) -> Tensor:
        tgt = tgt + self.dropout(branch)
        return tgt if self.pre_norm else self.norm(tgt)


class _AttnLayer(_Residual):
    """Attention + residual + LayerNorm (post-norm by default)."""

    def __init__(self, d_model: int, nhead: int, dropout: float, pre_norm: bool) -> None:
        super().__init__(d_model, dropout, pre_norm)
        self.attn = nn.MultiheadAttention(d_model, nhead, dropout=dropout, batch_first=True)
        self._xavier_init()

    def forward(
        self, tgt: Tensor, memory: Tensor | None, query_pos: Tensor, pos: Tensor | None = None,
        attn_mask: Tensor | None = None,
    ) -> Tensor:
        """``tgt``/``query_pos`` ``[B, Q, D]``; ``memory``/``pos`` ``[B, S, D]``.

        ``memory=None`` is self-attention (keys and values are the queries themselves).
        """
        q_in = self._branch_input(tgt)
        query = q_in + query_pos
        if memory is None:
            key, value = query, q_in
        else:
            key, value = memory + pos, memory
        out = self.attn(query, key, value, attn_mask=attn_mask, need_weights=False)[0]
        return self._add(tgt, out)


class _FFNLayer(_Residual):
    def __init__(self, d_model: int, dim_ff: int, dropout: float, pre_norm: bool) -> None:
        super().__init__(d_model, dropout, pre_norm)
        self.linear1 = nn.Linear(d_model, dim_ff)
        self.linear2 = nn.Linear(dim_ff, d_model)
        self._xavier_init()

    def forward(self, tgt: Tensor) -> Tensor:
        x = self._branch_input(tgt)
        return self._add(tgt, self.linear2(self.dropout(F.relu(self.linear1(x)))))


class MLP(nn.Module):
    """``num_layers`` linear layers with ReLU between them."""

    def __init__(self, in_dim: int, hidden_dim: int, out_dim: int, num_layers: int) -> None:
        super().__init__()
        dims = [in_dim] + [hidden_dim] * (num_layers - 1) + [out_dim]
        self.layers = nn.ModuleList(nn.Linear(a, b) for a, b in zip(dims[:-1], dims[1:]))

    def forward(self, x: Tensor) -> Tensor:
        for i, layer in enumerate(self.layers):
            x = layer(x)
            if i < len(self.layers) - 1:
                x = F.relu(x)
        return x


@HYP2FORMER_TRANSFORMER_DECODER_REGISTRY.register()
class H2FMaskedTransformerDecoder(nn.Module):
    """Masked-attention decoder.

    Args:
        in_channels: channels of the pixel-decoder scales.
        num_classes: ``K`` known classes (logits have ``K + 1`` with no-object last).
        hidden_dim: query width ``D``.
        num_queries: ``Q``.
        nheads, dim_feedforward, dropout, pre_norm: layer settings.
        dec_layers: number of masked-attention layers (Mask2Former's DEC_LAYERS - 1).
        mask_dim: channels ``E`` of the mask features.
        enforce_input_project: add a 1x1 projection even when channels already match.
    """

    @configurable
    def __init__(
        self,
        in_channels: int,
        mask_classification: bool = True,
        *,
        num_classes: int,
        hidden_dim: int,
        num_queries: int,
        nheads: int,
        dim_feedforward: int,
        dec_layers: int,
        pre_norm: bool,
        mask_dim: int,
        enforce_input_project: bool,
        dropout: float = 0.0,
    ) -> None:
        super().__init__()
        if not mask_classification:
            raise ValueError("H2FMaskedTransformerDecoder always classifies its masks")
        if dec_layers < 1:
            raise ValueError(f"dec_layers must be >= 1, got {dec_layers}")
        self.num_classes = num_classes
        self.num_queries = num_queries
        self.num_layers = dec_layers
        self.num_heads = nheads
        self.pe_layer = PositionEmbeddingSine(hidden_dim // 2)
        self.cross_attn = nn.ModuleList(
            _AttnLayer(hidden_dim, nheads, dropout, pre_norm) for _ in range(dec_layers)
        )
        self.self_attn = nn.ModuleList(
            _AttnLayer(hidden_dim, nheads, dropout, pre_norm) for _ in range(dec_layers)
        )
        self.ffn = nn.ModuleList(
            _FFNLayer(hidden_dim, dim_feedforward, dropout, pre_norm) for _ in range(dec_layers)
        )
        self.decoder_norm = nn.LayerNorm(hidden_dim)
        self.query_feat = nn.Embedding(num_queries, hidden_dim)
        self.query_embed = nn.Embedding(num_queries, hidden_dim)
        self.num_feature_levels = 3
        self.level_embed = nn.Embedding(self.num_feature_levels, hidden_dim)
        self.input_proj = nn.ModuleList()
        for _ in range(self.num_feature_levels):
            if in_channels != hidden_dim or enforce_input_project:
                conv = Conv2d(in_channels, hidden_dim, kernel_size=1)
                nn.init.kaiming_uniform_(conv.weight, a=1)
                nn.init.constant_(conv.bias, 0)
                self.input_proj.append(conv)
            else:
                self.input_proj.append(nn.Identity())
        self.class_embed = nn.Linear(hidden_dim, num_classes + 1)
        self.mask_embed = MLP(hidden_dim, hidden_dim, mask_dim, 3)

    @classmethod
    def from_config(cls, cfg, in_channels: int, mask_classification: bool = True) -> dict:
        mf = cfg.MODEL.MASK_FORMER
        if mf.DEC_LAYERS < 2:
            raise ValueError(f"MODEL.MASK_FORMER.DEC_LAYERS must be >= 2, got {mf.DEC_LAYERS}")
        return {
            "in_channels": in_channels,
            "mask_classification": mask_classification,
            "num_classes": cfg.MODEL.SEM_SEG_HEAD.NUM_CLASSES,
            "hidden_dim": mf.HIDDEN_DIM,
            "num_queries": mf.NUM_OBJECT_QUERIES,
            "nheads": mf.NHEADS,
            "dim_feedforward": mf.DIM_FEEDFORWARD,
            # Mask2Former counts the prediction on the learnable queries as a layer.
            "dec_layers": mf.DEC_LAYERS - 1,
            "pre_norm": mf.PRE_NORM,
            "mask_dim": cfg.MODEL.SEM_SEG_HEAD.MASK_DIM,
            "enforce_input_project": mf.ENFORCE_INPUT_PROJ,
            "dropout": mf.DROPOUT,
        }

    def forward(self, x: list[Tensor], mask_features: Tensor) -> dict:
        """See the registry docstring for shapes."""
        if len(x) != self.num_feature_levels:
            raise ValueError(f"expected {self.num_feature_levels} scales, got {len(x)}")
        srcs, poss, sizes = [], [], []
        for i, feat in enumerate(x):
            sizes.append(feat.shape[-2:])
            poss.append(self.pe_layer(feat).flatten(2).transpose(1, 2))
            src = self.input_proj[i](feat).flatten(2) + self.level_embed.weight[i][None, :, None]
            srcs.append(src.transpose(1, 2))
        b = mask_features.shape[0]
        query_pos = self.query_embed.weight[None].expand(b, -1, -1)
        output = self.query_feat.weight[None].expand(b, -1, -1)

        stages = [self._predict(output, mask_features, sizes[0])]
        for i in range(self.num_layers):
            lvl = i % self.num_feature_levels
            attn_mask = stages[-1].pop("attn_mask")
            output = self.cross_attn[i](output, srcs[lvl], query_pos, poss[lvl], attn_mask)
            output = self.self_attn[i](output, None, query_pos)
            output = self.ffn[i](output)
            stages.append(
                self._predict(output, mask_features, sizes[(i + 1) % self.num_feature_levels])
            )
        stages[-1].pop("attn_mask")
        out = stages[-1]
        out["aux_outputs"] = stages[:-1]
        return out

    def _predict(self, output: Tensor, mask_features: Tensor, attn_size) -> dict:
        """Heads on ``output`` ``[B, Q, D]``; the attention mask is for the next layer."""
        emb = self.decoder_norm(output)
        logits = self.class_embed(emb)
        masks = torch.einsum("bqc,bchw->bqhw", self.mask_embed(emb), mask_features)
        with torch.no_grad():
            small = F.interpolate(masks, size=attn_size, mode="bilinear", align_corners=False)
            # True = not attended. A query whose mask is empty attends everywhere.
            attn = small.sigmoid().flatten(2) < 0.5  # [B, Q, S]
            attn[attn.all(-1)] = False
            attn = attn[:, None].expand(-1, self.num_heads, -1, -1).flatten(0, 1)
        return {"pred_logits": logits, "pred_masks": masks, "query_embed": emb, "attn_mask": attn}
