"""Model components. Importing this module registers them."""

from .backbone.mobilenet_v2 import MobileNetV2Backbone, build_mobilenet_v2_backbone
from .criterion import SetCriterion
from .head import Hyp2FormerHead
from .matcher import HungarianMatcher
from .meta_arch import Hyp2Former
from .pixel_decoder.ms_deform_attn import MSDeformAttn
from .pixel_decoder.msdeform_pixel_decoder import (
    HYP2FORMER_PIXEL_DECODER_REGISTRY,
    H2FMSDeformAttnPixelDecoder,
)
from .postprocess import (
    HYP2FORMER_INFERENCE_HOOK_REGISTRY,
    KnownRejection,
    MaskQualityTerm,
    PostProcessor,
    QuerySelection,
    UnknownMining,
)
from .transformer_decoder.masked_decoder import (
    HYP2FORMER_TRANSFORMER_DECODER_REGISTRY,
    H2FMaskedTransformerDecoder,
)

__all__ = [
    "Hyp2Former",
    "Hyp2FormerHead",
    "H2FMSDeformAttnPixelDecoder",
    "H2FMaskedTransformerDecoder",
    "HYP2FORMER_PIXEL_DECODER_REGISTRY",
    "HYP2FORMER_TRANSFORMER_DECODER_REGISTRY",
    "HungarianMatcher",
    "SetCriterion",
    "MSDeformAttn",
    "MobileNetV2Backbone",
    "build_mobilenet_v2_backbone",
    "HYP2FORMER_INFERENCE_HOOK_REGISTRY",
    "PostProcessor",
    "QuerySelection",
    "UnknownMining",
    "KnownRejection",
    "MaskQualityTerm",
]
