"""Mask logits from the decoder's resolution to the output image: the one resize rule of
inference (eager and exported alike)."""

from __future__ import annotations

import torch.nn.functional as F
from torch import Tensor

__all__ = ["masks_at_output"]


def masks_at_output(low: Tensor, padded_hw: tuple[int, int], image_hw: tuple[int, int],
                    out_hw: tuple[int, int], always_resize: bool = False) -> Tensor:
    """Upsample ``[N, h, w]`` mask logits to the padded input (bilinear), drop the padding, and
    resize to the output size (bilinear, as detectron2's ``sem_seg_postprocess``).

    Args:
        low: ``[N, h, w]`` mask logits.
        padded_hw: size of the padded input batch.
        image_hw: size of the image inside it.
        out_hw: output size (the original image's).
        always_resize: resize even where ``image_hw == out_hw`` (an identity then; for exporters,
            which cannot branch on sizes).

    Returns:
        ``[N, H_out, W_out]`` mask logits.
    """
    up = F.interpolate(low[None], size=padded_hw, mode="bilinear", align_corners=False)[0]
    up = up[:, : image_hw[0], : image_hw[1]]
    if not always_resize and tuple(up.shape[-2:]) == tuple(out_hw):  # the resize would be the identity
        return up
    return F.interpolate(up[None], size=out_hw, mode="bilinear", align_corners=False)[0]
