"""Mask logits from the decoder's resolution to the output image: the one resize rule of
inference (eager and exported alike), and the case where it is a plain ×4 upsampling, which the
cap's bounds and the competition's bands rely on."""

from __future__ import annotations

import torch.nn.functional as F
from torch import Tensor

__all__ = ["STRIDE", "masks_at_output", "plain_upsampling"]

STRIDE = 4  # padded input pixels per low-resolution mask pixel


def plain_upsampling(low_hw: tuple[int, int], padded_hw: tuple[int, int], image_hw: tuple[int, int],
                     out_hw: tuple[int, int]) -> bool:
    """Whether :func:`masks_at_output` of masks ``low_hw`` is their ×:data:`STRIDE` upsampling,
    cropped: the masks are at 1 / :data:`STRIDE` of the padded input and the output is the image
    inside it (no second resize). Each output row then interpolates from two known source rows
    with weights that are multiples of 1/8 (exact), so the upsampling can be made by parts."""
    h, w = low_hw
    return tuple(padded_hw) == (STRIDE * h, STRIDE * w) and tuple(image_hw) == tuple(out_hw)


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
