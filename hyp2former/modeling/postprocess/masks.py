"""One image's mask logits and the sizes that take them to output resolution
(:class:`ImageMasks`), handed from the pipeline to the cap, the competition and the after-pass."""

from __future__ import annotations

from dataclasses import dataclass

from torch import Tensor

from .resize import masks_at_output

__all__ = ["ImageMasks"]


@dataclass
class ImageMasks:
    """One image's mask logits and the sizes that take them to output resolution.

    Attributes:
        low: ``[Q, h, w]`` mask logits at the decoder's resolution.
        padded_hw: the padded input's size; image_hw: the image inside it; out_hw: the output's.
        full: ``[Q, H_out, W_out]`` every query's mask at output resolution, when already made
            (semantic or instance outputs need them); ``None``: the competition makes those of
            the queries that compete (:func:`~.competition.compete_masks`).
    """

    low: Tensor
    padded_hw: tuple[int, int]
    image_hw: tuple[int, int]
    out_hw: tuple[int, int]
    full: Tensor | None = None

    @classmethod
    def at_output_resolution(cls, masks: Tensor) -> ImageMasks:
        """Masks ``[Q, H, W]`` already at output resolution (no resize)."""
        hw = tuple(masks.shape[-2:])
        return cls(masks, hw, hw, hw, full=masks)

    def at_output(self, queries: Tensor | None = None) -> Tensor:
        """``[N, H_out, W_out]`` mask logits of ``queries`` (``[N]`` long; ``None``: all)."""
        if self.full is not None:
            return self.full if queries is None else self.full[queries]
        low = self.low if queries is None else self.low[queries]
        return masks_at_output(low, self.padded_hw, self.image_hw, self.out_hw)
