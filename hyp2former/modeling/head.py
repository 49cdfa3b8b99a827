"""Segmentation head: pixel decoder + masked transformer decoder."""

from __future__ import annotations

from detectron2.config import configurable
from detectron2.layers import ShapeSpec
from detectron2.modeling import SEM_SEG_HEADS_REGISTRY
from torch import Tensor, nn

from .pixel_decoder.msdeform_pixel_decoder import build_pixel_decoder
from .transformer_decoder.masked_decoder import build_transformer_decoder

__all__ = ["Hyp2FormerHead"]


@SEM_SEG_HEADS_REGISTRY.register()
class Hyp2FormerHead(nn.Module):
    """Runs the pixel decoder on backbone features and the transformer decoder on its output.

    Args:
        pixel_decoder: module with ``forward_features(features) -> (mask_features, _, scales)``.
        predictor: transformer decoder, ``predictor(scales, mask_features) -> dict``.
    """

    @configurable
    def __init__(self, *, pixel_decoder: nn.Module, predictor: nn.Module) -> None:
        super().__init__()
        self.pixel_decoder = pixel_decoder
        self.predictor = predictor

    @classmethod
    def from_config(cls, cfg, input_shape: dict[str, ShapeSpec]) -> dict:
        ssh = cfg.MODEL.SEM_SEG_HEAD
        shapes = {k: v for k, v in input_shape.items() if k in ssh.IN_FEATURES}
        missing = [f for f in ssh.IN_FEATURES if f not in input_shape]
        if missing:
            raise ValueError(
                f"MODEL.SEM_SEG_HEAD.IN_FEATURES {missing} are not backbone outputs "
                f"{sorted(input_shape)}"
            )
        if cfg.MODEL.MASK_FORMER.TRANSFORMER_IN_FEATURE != "multi_scale_pixel_decoder":
            raise ValueError(
                "MODEL.MASK_FORMER.TRANSFORMER_IN_FEATURE must be 'multi_scale_pixel_decoder' "
                f"for the masked-attention decoder, got {cfg.MODEL.MASK_FORMER.TRANSFORMER_IN_FEATURE!r}"
            )
        return {
            "pixel_decoder": build_pixel_decoder(cfg, shapes),
            "predictor": build_transformer_decoder(cfg, ssh.CONVS_DIM, mask_classification=True),
        }

    def forward(self, features: dict[str, Tensor]) -> dict:
        """``features``: backbone outputs. Returns the decoder's dict (see its registry)."""
        mask_features, _, scales = self.pixel_decoder.forward_features(features)
        return self.predictor(scales, mask_features)
