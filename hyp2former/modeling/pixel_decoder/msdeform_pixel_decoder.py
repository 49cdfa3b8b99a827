"""Multi-scale deformable-attention pixel decoder (Mask2Former's pixel decoder design).

A deformable transformer encoder refines res3–res5 jointly; an FPN-style top-down path adds
the stride-4 feature and produces the per-pixel mask embedding.
"""

from __future__ import annotations

from typing import Callable

import fvcore.nn.weight_init as weight_init
import torch
import torch.nn.functional as F
from detectron2.config import configurable
from detectron2.layers import Conv2d, ShapeSpec, get_norm
from detectron2.utils.registry import Registry
from torch import Tensor, nn

from ..position_encoding import PositionEmbeddingSine
from .ms_deform_attn import MSDeformAttn

__all__ = ["HYP2FORMER_PIXEL_DECODER_REGISTRY", "H2FMSDeformAttnPixelDecoder", "build_pixel_decoder"]

HYP2FORMER_PIXEL_DECODER_REGISTRY = Registry("HYP2FORMER_PIXEL_DECODER")
HYP2FORMER_PIXEL_DECODER_REGISTRY.__doc__ = """
Pixel decoders of Hyp2Former. A registered class is called as ``cls(cfg, input_shape)``
(``input_shape``: ``dict[str, ShapeSpec]`` of the backbone) and its
``forward_features(features)`` must return ``(mask_features [B, mask_dim, H/4, W/4],
transformer_encoder_features [B, C, h, w] or None, multi_scale_features: list of 3 tensors
[B, C, h_i, w_i], lowest resolution first)``.
"""


def build_pixel_decoder(cfg, input_shape: dict[str, ShapeSpec]) -> nn.Module:
    name = cfg.MODEL.SEM_SEG_HEAD.PIXEL_DECODER_NAME
    return HYP2FORMER_PIXEL_DECODER_REGISTRY.get(name)(cfg, input_shape)


class _EncoderLayer(nn.Module):
    """Deformable self-attention + FFN, post-norm."""

    def __init__(
        self, d_model: int, d_ffn: int, dropout: float, n_levels: int, n_heads: int,
        n_points: int, backend: str,
    ) -> None:
        super().__init__()
        self.self_attn = MSDeformAttn(d_model, n_levels, n_heads, n_points, backend)
        self.norm1 = nn.LayerNorm(d_model)
        self.linear1 = nn.Linear(d_model, d_ffn)
        self.linear2 = nn.Linear(d_ffn, d_model)
        self.norm2 = nn.LayerNorm(d_model)
        self.dropout = nn.Dropout(dropout)

    def forward(self, src: Tensor, pos: Tensor, ref: Tensor, shapes: list[tuple[int, int]]) -> Tensor:
        src = self.norm1(src + self.dropout(self.self_attn(src + pos, ref, src, shapes)))
        ffn = self.linear2(self.dropout(F.relu(self.linear1(src))))
        return self.norm2(src + self.dropout(ffn))


def _encoder_reference_points(shapes: list[tuple[int, int]], n_levels: int, device) -> Tensor:
    """Pixel centres of every level, normalised to ``[0, 1]``: ``[1, S, L, 2]`` (x, y)."""
    refs = []
    for h, w in shapes:
        ys, xs = torch.meshgrid(
            (torch.arange(h, device=device, dtype=torch.float32) + 0.5) / h,
            (torch.arange(w, device=device, dtype=torch.float32) + 0.5) / w,
            indexing="ij",
        )
        refs.append(torch.stack([xs.reshape(-1), ys.reshape(-1)], -1))
    ref = torch.cat(refs, 0)
    return ref[None, :, None, :].expand(1, -1, n_levels, -1)


@HYP2FORMER_PIXEL_DECODER_REGISTRY.register()
class H2FMSDeformAttnPixelDecoder(nn.Module):
    """Deformable-attention pixel decoder.

    Args:
        input_shape: backbone feature shapes, e.g. ``{"res2": ShapeSpec(channels, stride)}``.
        transformer_in_features: levels refined by the encoder, e.g. res3–res5.
        conv_dim: channels ``C`` of the encoder and FPN.
        mask_dim: channels of the mask embedding.
        norm: detectron2 norm name of the FPN convs (``"GN"``).
        transformer_enc_layers, transformer_nheads, transformer_n_points,
        transformer_dim_feedforward, transformer_dropout: encoder settings.
        backend: deformable attention backend.
        common_stride: stride of ``mask_features`` (4).
    """

    @configurable
    def __init__(
        self,
        input_shape: dict[str, ShapeSpec],
        *,
        transformer_in_features: list[str],
        conv_dim: int,
        mask_dim: int,
        norm: str | Callable = "GN",
        transformer_enc_layers: int = 6,
        transformer_nheads: int = 8,
        transformer_n_points: int = 4,
        transformer_dim_feedforward: int = 1024,
        transformer_dropout: float = 0.0,
        backend: str = "pytorch",
        common_stride: int = 4,
    ) -> None:
        super().__init__()
        shapes = sorted(input_shape.items(), key=lambda kv: kv[1].stride)
        self.in_features = [k for k, _ in shapes]
        missing = [f for f in transformer_in_features if f not in input_shape]
        if missing:
            raise ValueError(f"transformer_in_features {missing} not in backbone outputs {self.in_features}")
        # Encoder levels, highest resolution first in the backbone order; stored low-res first.
        tr = sorted(transformer_in_features, key=lambda k: input_shape[k].stride)
        self.transformer_in_features = tr[::-1]
        self.n_levels = len(tr)
        self.common_stride = common_stride
        self.input_proj = nn.ModuleList()
        for name in self.transformer_in_features:
            proj = nn.Sequential(
                nn.Conv2d(input_shape[name].channels, conv_dim, kernel_size=1),
                nn.GroupNorm(32 if conv_dim % 32 == 0 else 1, conv_dim),
            )
            nn.init.xavier_uniform_(proj[0].weight, gain=1)
            nn.init.constant_(proj[0].bias, 0)
            self.input_proj.append(proj)
        self.layers = nn.ModuleList(
            _EncoderLayer(
                conv_dim, transformer_dim_feedforward, transformer_dropout, self.n_levels,
                transformer_nheads, transformer_n_points, backend,
            )
            for _ in range(transformer_enc_layers)
        )
        self.level_embed = nn.Parameter(torch.empty(self.n_levels, conv_dim))
        nn.init.normal_(self.level_embed)
        self.pe_layer = PositionEmbeddingSine(conv_dim // 2)

        self.mask_features = Conv2d(conv_dim, mask_dim, kernel_size=1)
        weight_init.c2_xavier_fill(self.mask_features)

        # FPN on the levels finer than the encoder's finest (res2 for strides 4..32).
        finest_tr_stride = input_shape[tr[0]].stride
        fpn_feats = [k for k in self.in_features if input_shape[k].stride < finest_tr_stride]
        if not fpn_feats or input_shape[fpn_feats[0]].stride != common_stride:
            raise ValueError(f"need a backbone output at stride {common_stride} below {tr}")
        self.fpn_features = fpn_feats[::-1]  # coarse to fine
        use_bias = norm == ""
        self.lateral_convs = nn.ModuleList()
        self.output_convs = nn.ModuleList()
        for name in self.fpn_features:
            lateral = Conv2d(
                input_shape[name].channels, conv_dim, kernel_size=1, bias=use_bias,
                norm=get_norm(norm, conv_dim),
            )
            output = Conv2d(
                conv_dim, conv_dim, kernel_size=3, padding=1, bias=use_bias,
                norm=get_norm(norm, conv_dim), activation=F.relu,
            )
            weight_init.c2_xavier_fill(lateral)
            weight_init.c2_xavier_fill(output)
            self.lateral_convs.append(lateral)
            self.output_convs.append(output)
        self.maskformer_num_feature_levels = 3

    @classmethod
    def from_config(cls, cfg, input_shape: dict[str, ShapeSpec]) -> dict:
        ssh = cfg.MODEL.SEM_SEG_HEAD
        return {
            "input_shape": {k: v for k, v in input_shape.items() if k in ssh.IN_FEATURES},
            "transformer_in_features": list(ssh.DEFORMABLE_TRANSFORMER_ENCODER_IN_FEATURES),
            "conv_dim": ssh.CONVS_DIM,
            "mask_dim": ssh.MASK_DIM,
            "norm": ssh.NORM,
            "transformer_enc_layers": ssh.TRANSFORMER_ENC_LAYERS,
            "transformer_nheads": ssh.DEFORMABLE_TRANSFORMER_ENCODER_N_HEADS,
            "transformer_n_points": ssh.DEFORMABLE_TRANSFORMER_ENCODER_N_POINTS,
            "transformer_dim_feedforward": ssh.DEFORMABLE_TRANSFORMER_ENCODER_DIM_FEEDFORWARD,
            "transformer_dropout": cfg.MODEL.MASK_FORMER.DROPOUT,
            "backend": ssh.DEFORMABLE_ATTENTION_BACKEND,
            "common_stride": ssh.COMMON_STRIDE,
        }

    def forward_features(
        self, features: dict[str, Tensor]
    ) -> tuple[Tensor, Tensor, list[Tensor]]:
        """``features``: backbone outputs ``{name: [B, C_i, H_i, W_i]}``.

        Returns ``(mask_features [B, mask_dim, H/4, W/4], encoder output at the lowest
        resolution [B, C, h, w], three encoder levels [B, C, h_i, w_i] low-res first)``.
        """
        srcs, poss, shapes = [], [], []
        for i, name in enumerate(self.transformer_in_features):
            x = self.input_proj[i](features[name])
            shapes.append((x.shape[2], x.shape[3]))
            pos = self.pe_layer(x) + self.level_embed[i].view(1, -1, 1, 1)
            srcs.append(x.flatten(2).transpose(1, 2))
            poss.append(pos.flatten(2).transpose(1, 2).to(x.dtype))
        src = torch.cat(srcs, 1)  # [B, S, C]
        pos = torch.cat(poss, 1)
        ref = _encoder_reference_points(shapes, self.n_levels, src.device)
        ref = ref.expand(src.shape[0], -1, -1, -1).to(src.dtype)
        for layer in self.layers:
            src = layer(src, pos, ref, shapes)  # Python sizes (symbolic under an exporter)

        b, _, c = src.shape
        # Contiguous NCHW: the transposed view has channels-last strides, on which bilinear
        # upsampling is several times slower (and returns a channels-last copy).
        outs = [
            y.transpose(1, 2).reshape(b, c, h, w).contiguous()
            for y, (h, w) in zip(src.split([h * w for h, w in shapes], dim=1), shapes)
        ]
        # Top-down: add the finer backbone levels to the finest encoder output.
        y = outs[-1]
        for name, lateral, output in zip(self.fpn_features, self.lateral_convs, self.output_convs):
            cur = lateral(features[name])
            y = output(cur + F.interpolate(y, size=cur.shape[-2:], mode="bilinear", align_corners=False))
        multi_scale = outs[: self.maskformer_num_feature_levels]
        return self.mask_features(y), outs[0], multi_scale
