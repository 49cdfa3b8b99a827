"""The network's outputs memoised per input image, for evaluation passes that differ only after
the network (mining mode, K, β, object threshold, diagnostics).

A memo is a plain dict (``Hyp2Former.head_outputs_memo``; :func:`hyp2former.experiments.protocol.evaluate`
sets one per model and split); its key is an image's ``file_name`` with its resized and padded
sizes, so the same file at another size is a new entry.
"""

from __future__ import annotations

import torch
from detectron2.structures import ImageList

__all__ = ["MEMO_PER_IMAGE", "MEMO_SHARED", "recall", "store"]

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
