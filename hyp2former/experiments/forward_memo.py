"""The network's outputs memoised per input image, for evaluation passes that differ only after
the network (mining mode, K, β, object threshold, diagnostics).

A memo is a plain dict (:func:`hyp2former.experiments.protocol.evaluate` keeps one per model and
split); its key is an image's ``file_name`` with its resized and padded sizes, so the same file
at another size is a new entry. :class:`MemoizedModel` is a model's inference with a memo: the
network runs for images the memo lacks, the post-processing pipeline for every image.
"""

from __future__ import annotations

import torch
from detectron2.structures import ImageList
from torch import nn

__all__ = ["MEMO_PER_IMAGE", "MEMO_SHARED", "MemoizedModel", "recall", "store"]

# What inference reads from the network's outputs, per image (``[Q, ...]``) and shared.
MEMO_PER_IMAGE = ("pred_logits", "pred_masks", "hyp_embed")
MEMO_SHARED = ("hyp_proxies",)


def _keys(memo: dict | None, batched_inputs: list[dict], images: ImageList) -> list[tuple] | None:
    names = [x.get("file_name") for x in batched_inputs]
    if memo is None or None in names:
        return None
    padded = tuple(images.tensor.shape[-2:])
    return [(n, tuple(s), padded) for n, s in zip(names, images.image_sizes)]


def recall(memo: dict | None, batched_inputs: list[dict], images: ImageList) -> dict | None:
    """The memoised outputs of this batch (``[B, ...]`` stacks), or ``None`` if any image is new."""
    keys = _keys(memo, batched_inputs, images)
    if keys is None or any(k not in memo for k in keys):
        return None
    entries = [memo[k] for k in keys]
    out = {k: torch.stack([e[k] for e in entries]) for k in MEMO_PER_IMAGE if k in entries[0]}
    out.update({k: entries[0][k] for k in MEMO_SHARED if k in entries[0]})
    return out


def store(memo: dict | None, batched_inputs: list[dict], images: ImageList, outputs: dict) -> None:
    """Memoise each image's outputs of this batch (nothing without a memo or file names)."""
    keys = _keys(memo, batched_inputs, images)
    if keys is None:
        return
    shared = {k: outputs[k] for k in MEMO_SHARED if k in outputs}
    for i, key in enumerate(keys):
        memo[key] = {**{k: outputs[k][i] for k in MEMO_PER_IMAGE if k in outputs}, **shared}


class MemoizedModel:
    """``model``'s inference (``batched_inputs -> results``, as ``model(batched_inputs)`` in eval
    mode) with its network outputs memoised in ``memo`` (``None``: no memo)."""

    def __init__(self, model: nn.Module, memo: dict | None) -> None:
        self.model, self.memo = model, memo

    def network_outputs(self, batched_inputs: list[dict]) -> tuple[ImageList, dict]:
        """The preprocessed batch and its network outputs, from the memo where it has them."""
        images = self.model.preprocess(batched_inputs)
        outputs = recall(self.memo, batched_inputs, images)
        if outputs is None:
            outputs = self.model.network_outputs(images)
            store(self.memo, batched_inputs, images, outputs)
        return images, outputs

    def __call__(self, batched_inputs: list[dict]) -> list[dict]:
        images, outputs = self.network_outputs(batched_inputs)
        return self.model.inference(batched_inputs, images, outputs)
