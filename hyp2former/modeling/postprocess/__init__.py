"""Hyp2Former's post-processing pipeline (:class:`PostProcessor`): known selection, the
unknown-mining inference hook with its options, the segment cap, the mask competition and merge,
and the panoptic / semantic / instance outputs. See :mod:`.pipeline` for the stages."""

from .competition import Competition, compete, compete_at_output, compete_banded
from .extensions import KnownRejection, MaskQualityTerm, mask_quality
from .hooks import (
    HYP2FORMER_INFERENCE_HOOK_REGISTRY,
    MODES,
    AllRemaining,
    ClosedWorld,
    HierarchyMining,
    build_inference_hook,
)
from .masks import ImageMasks
from .mining import UnknownMining
from .pipeline import PostProcessor
from .resize import masks_at_output
from .selection import QuerySelection

__all__ = [
    "HYP2FORMER_INFERENCE_HOOK_REGISTRY",
    "MODES",
    "AllRemaining",
    "ClosedWorld",
    "Competition",
    "HierarchyMining",
    "ImageMasks",
    "KnownRejection",
    "MaskQualityTerm",
    "PostProcessor",
    "QuerySelection",
    "UnknownMining",
    "build_inference_hook",
    "compete",
    "compete_at_output",
    "compete_banded",
    "mask_quality",
    "masks_at_output",
]
