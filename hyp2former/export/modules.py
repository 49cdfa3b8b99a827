"""The two exported graphs of a ``Hyp2Former`` model: the network and its post-processing.

Both are thin ``nn.Module`` views of a built model that reuse its parts; nothing of the model's
inference is written a second time here:

* :class:`ExportableNetwork`: the normalised, padded image ``[1, 3, H, W]`` -> the per-query
  outputs (class logits, mask logits and, with the hyperbolic branch, the query embeddings and
  the node proxies, which do not depend on the image and are stored as a constant).
* :class:`ExportablePostprocess`: those outputs -> the panoptic map and per-query segment
  arrays, through the model's own post-processing pipeline at fixed shapes
  (:meth:`~hyp2former.modeling.PostProcessor.dense`: known selection, unknown mining with its
  options, cap and merge, on masks resized by the one resize rule of inference).
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from ..modeling.inference_copy import ChannelsLast
from ..modeling.meta_arch import run_network
from ..modeling.postprocess.anomaly import DENSE_MAPS

__all__ = ["ExportableNetwork", "ExportablePostprocess", "NETWORK_OUTPUTS", "POSTPROCESS_OUTPUTS",
           "postprocess_inputs", "postprocess_outputs"]

NETWORK_OUTPUTS = ("pred_logits", "pred_masks", "hyp_embed", "hyp_proxies")
POSTPROCESS_OUTPUTS = ("panoptic", "first", "category", "isthing", "score", "area")


def postprocess_outputs(anomaly: bool) -> tuple[str, ...]:
    """The post-processing graph's outputs: :data:`POSTPROCESS_OUTPUTS`, then ``anomaly`` (a
    dense anomaly map ``[H, W]``, ``MODEL.HYP2FORMER.MINING.ANOMALY_MAP`` one of
    :data:`~hyp2former.modeling.postprocess.anomaly.DENSE_MAPS`) when on."""
    return POSTPROCESS_OUTPUTS + (("anomaly",) if anomaly else ())


def postprocess_inputs(hyperbolic: bool) -> tuple[str, ...]:
    """Names of the post-processing graph's inputs, in order."""
    return ("pred_logits", "pred_masks", "image_hw", "out_hw") + (("hyp_embed", "hyp_proxies") if hyperbolic else ())


def _size(hw: Tensor) -> tuple:
    """``(H, W)`` from a ``[2]`` long tensor (ONNX: read as values), or from the shape of an empty
    ``[H, W, 0]`` tensor (TorchScript, :func:`hyp2former_runtime.backends.size_carrier`)."""
    if hw.dim() == 3:
        return hw.shape[0], hw.shape[1]
    ih, iw = hw.tolist()
    return ih, iw


class ExportableNetwork(nn.Module):
    """The network of a ``Hyp2Former`` model, image to per-query outputs.

    ``forward(image)``: ``image`` ``[1, 3, H, W]`` float32, normalised (``(x - mean) / std`` in
    the model's input format) and zero-padded to a multiple of the size divisibility. Returns
    ``pred_logits [1, Q, K+1]``, ``pred_masks [1, Q, H/4, W/4]`` and, with the hyperbolic branch,
    ``hyp_embed [1, Q, D]`` (Lorentz space components) and ``hyp_proxies [P, D]``, all float32.
    With the model's ``MODEL.PRECISION bfloat16`` the backbone and head run in bfloat16 as in the
    model (:func:`~hyp2former.modeling.meta_arch.run_network`); a traced graph keeps the casts.
    The backbone is the one the model's inference runs (``Hyp2Former.inference_backbone``): with
    ``MODEL.FOLD_NORMS`` the graph holds the folded convolutions; with ``MODEL.CHANNELS_LAST`` and
    ``memory_format`` its layout conversions too (an ONNX graph has no memory format: the exporter
    passes ``memory_format=False`` there, and the runtime picks its own layout).
    """

    def __init__(self, model: nn.Module, memory_format: bool = True) -> None:
        super().__init__()
        backbone = model.inference_backbone()
        self.backbone = backbone.module if isinstance(backbone, ChannelsLast) and not memory_format else backbone
        self.sem_seg_head = model.sem_seg_head
        self.hyperbolic = model.hyperbolic
        self.precision = str(model.precision)
        if self.hyperbolic is not None:
            with torch.no_grad():
                proxies = self.hyperbolic.proxies(self.hyperbolic.curvature()).detach().clone()
            self.register_buffer("proxies", proxies, persistent=False)

    @property
    def output_names(self) -> tuple[str, ...]:
        return NETWORK_OUTPUTS if self.hyperbolic is not None else NETWORK_OUTPUTS[:2]

    def forward(self, image: Tensor) -> tuple[Tensor, ...]:
        outputs = run_network(self.backbone, self.sem_seg_head, image, self.precision)
        if self.hyperbolic is None:
            return outputs["pred_logits"], outputs["pred_masks"]
        emb = self.hyperbolic.embed_head(outputs["query_embed"], self.hyperbolic.curvature())
        return outputs["pred_logits"], outputs["pred_masks"], emb, self.proxies


class ExportablePostprocess(nn.Module):
    """The panoptic inference of a ``Hyp2Former`` model, with its unknown mining.

    Args:
        model: a built ``Hyp2Former`` (its ``postprocess`` pipeline and ``hyperbolic`` branch
            are used as they are).
        mask_stride: padded input size / mask size (4).

    ``forward(pred_logits [1, Q, K+1], pred_masks [1, Q, h, w], image_hw [2] long, out_hw [2] long,
    hyp_embed [1, Q, D], hyp_proxies [P, D])`` (the last two with the hyperbolic branch only):
    ``image_hw`` is the resized image inside the padded input, ``out_hw`` the size to return
    (the original image's); for tracing, each may instead be an empty ``[H, W, 0]`` tensor
    (:func:`hyp2former_runtime.backends.size_carrier`). Returns ``panoptic [H_out, W_out]``
    int32 and per query ``[Q]``: ``first`` int32, ``category`` long, ``isthing`` bool, ``score``
    float32, ``area`` long (see :meth:`~hyp2former.modeling.PostProcessor.dense`).
    """

    def __init__(self, model: nn.Module, mask_stride: int = 4) -> None:
        super().__init__()
        if model.postprocess.anomaly_map_kind == "segment":
            raise ValueError(f"the exported post-processing gives the dense anomaly maps only: export with "
                             f"MODEL.HYP2FORMER.MINING.ANOMALY_MAP one of {DENSE_MAPS} (or '')")
        self.postprocess = model.postprocess
        self.hyperbolic = model.hyperbolic
        self.mask_stride = mask_stride

    @property
    def input_names(self) -> tuple[str, ...]:
        return postprocess_inputs(self.hyperbolic is not None)

    @property
    def output_names(self) -> tuple[str, ...]:
        """:data:`POSTPROCESS_OUTPUTS`, and ``anomaly`` (the dense anomaly map) when the model has it on."""
        return postprocess_outputs(self.postprocess.anomaly_map_kind in DENSE_MAPS)

    def forward(self, pred_logits: Tensor, pred_masks: Tensor, image_hw: Tensor, out_hw: Tensor,
                hyp_embed: Tensor | None = None, hyp_proxies: Tensor | None = None) -> tuple[Tensor, ...]:
        h, w = pred_masks.shape[-2:]
        ih, iw = _size(image_hw)
        oh, ow = _size(out_hw)
        if not torch.jit.is_tracing():  # (the exporter's bounds for its symbolic sizes)
            for size, bound in ((ih, self.mask_stride * h), (iw, self.mask_stride * w)):
                torch._check(size >= 1)
                torch._check(size <= bound)
            torch._check(oh >= 1)
            torch._check(ow >= 1)
        distances = None
        if self.hyperbolic is not None and hyp_embed is not None and hyp_proxies is not None:
            distances = self.hyperbolic.distances(hyp_embed, hyp_proxies, dense=True)  # [1, Q, P]
        return self.postprocess.dense(pred_logits, pred_masks, distances, (self.mask_stride * h, self.mask_stride * w),
                                      (ih, iw), (oh, ow))
