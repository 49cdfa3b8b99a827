"""The COCO panoptic PNG codec (``id = R + 256 G + 256² B``), for the training side: it lives in
:mod:`hyp2former_runtime.panoptic_codec`, the NumPy-only package that deployment uses too."""

from hyp2former_runtime.panoptic_codec import id2rgb, rgb2id

__all__ = ["id2rgb", "rgb2id"]
