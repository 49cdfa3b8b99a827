"""One image's masks on their way to output resolution, and the route its mask competition
takes (:meth:`ImageMasks.compete`): band by band where the output is the ×4 upsampling
(:func:`~.competition.compete_at_output`, the default) or on whole masks — the same result by
each. The bands are the default because they were the faster in every measured case
(``benchmarks/bench_mining.py``, ``docs/BENCHMARKS.md``); whole masks stay for the cases the bands
do not cover (a second resize to the original image) and as the reference the tests compare with."""

from __future__ import annotations

from dataclasses import dataclass

from torch import Tensor

from .competition import compete, compete_at_output
from .resize import masks_at_output

__all__ = ["ROUTES", "ImageMasks"]

ROUTES = ("bands", "whole")


@dataclass
class ImageMasks:
    """One image's mask logits and the sizes that take them to output resolution.

    Attributes:
        low: ``[Q, h, w]`` mask logits at the decoder's resolution.
        padded_hw: the padded input's size; image_hw: the image inside it; out_hw: the output's.
        full: ``[Q, H_out, W_out]`` every query's mask at output resolution, when already made
            (semantic or instance outputs need them); ``None``: made only for the queries that
            compete, and band by band where possible (:meth:`compete`).
        route: ``bands`` (band by band where the output is the ×4 upsampling, else whole
            masks) or ``whole`` (whole masks always); the same result.
    """

    low: Tensor
    padded_hw: tuple[int, int]
    image_hw: tuple[int, int]
    out_hw: tuple[int, int]
    full: Tensor | None = None
    route: str = "bands"

    def __post_init__(self) -> None:
        if self.route not in ROUTES:
            raise ValueError(f"the competition's route must be one of {ROUTES}, got {self.route!r}")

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

    def compete(self, queries: Tensor, scores: Tensor, overlap_threshold: float) -> tuple[Tensor, Tensor, Tensor]:
        """The mask competition (:func:`compete`) of the sorted ``queries [N]``
        with competition ``scores [N]``, at output resolution: ``winner [H, W]`` (row of
        ``queries``), ``won_fg [H, W]``, ``valid [N]``."""
        if self.full is not None:
            return compete(self.full[queries], scores, overlap_threshold, overwrite=True)
        return compete_at_output(self.low[queries], scores, overlap_threshold, self.padded_hw, self.image_hw,
                                 self.out_hw, banded=self.route != "whole")
