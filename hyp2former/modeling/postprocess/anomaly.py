"""The per-pixel anomaly maps (``MODEL.HYP2FORMER.MINING.ANOMALY_MAP``): one image's unknown score
``[H_out, W_out]`` float32 in ``[0, 1]``, computed after the selections from what inference
already has (class logits, low-resolution mask logits, the unknown selection).

Two families (docs/METHOD.md, "The anomaly maps"):

* ``segment``: the value of each unknown *segment*'s query on its pixels, 0 elsewhere; it needs
  the panoptic result (:func:`segment_map`), so it has no fixed-shape form (not exported).
* The dense maps (:data:`DENSE_MAPS`), one formula each on the decoder's mask resolution
  ``[h, w]``, resized to the output by the one resize rule of inference (:func:`dense_map`,
  which eager inference and the exported post-processing graph both call):

  - ``dense``: ``max_q c_q · σ(m_q)`` over the unknown candidates ``q`` (before any cap), ``c_q``
    the candidate's competition score; 0 where no candidate's mask reaches;
  - ``hierarchy``: every query's hierarchy evidence weighted by its share of the pixel:
    ``Σ_q a_q(x) u_q``, ``a_q(x) = o_q σ(m_q(x)) / (Σ_q' o_q' σ(m_q'(x)) + ε)`` with ``o_q``
    the objectness ``1 − p_q(no object)``, and ``u_q = 1 − exp(−max(s_q, 0))`` for the
    hierarchy mining's candidates (object-consistent, not kept as known; ``s_q`` the mining
    score ``S_div + β S_hier``), 0 for every other query;
  - ``rba``: RbA's "rejected by all" (Nayal et al., ICCV 2023; NazirNayal8/RbA's
    ``get_RbA``): ``−Σ_k tanh(l_k(x))`` with Mask2Former's per-pixel class scores
    ``l_k(x) = Σ_q softmax(z_q)_k σ(m_q(x))`` over the ``K`` known classes (no-object dropped
    after the softmax), mapped to ``[0, 1]`` by ``exp`` (monotone: the same ranking);
  - ``max_softmax``: ``1 − max_k softmax_k(l(x))``;
  - ``max_logit``: ``−max_k l_k(x)``, mapped to ``[0, 1]`` by ``exp``.

  RbA's code upsamples the mask logits to the image before the sigmoid and the sum over
  queries; these maps sum at the mask resolution (a quarter of the input's side) and resize the
  map, which differs from it only inside a 4-pixel cell and costs one resized map instead of
  ``Q`` resized masks.
"""

from __future__ import annotations

import torch
from torch import Tensor

from .masks import ImageMasks
from .resize import masks_at_output
from .selection import QuerySelection

__all__ = ["ANOMALY_MAPS", "DENSE_MAPS", "class_scores", "dense_map", "low_resolution_map", "segment_map"]

CLASS_SCORE_MAPS = ("rba", "max_softmax", "max_logit")  # from Mask2Former's per-pixel class scores alone
DENSE_MAPS = ("dense", "hierarchy", *CLASS_SCORE_MAPS)
ANOMALY_MAPS = ("", "segment", *DENSE_MAPS)  # MODEL.HYP2FORMER.MINING.ANOMALY_MAP ('': off)
NEEDS_UNKNOWNS = ("segment", "dense", "hierarchy")  # read the unknown selection (an open-world mining mode)
ASSIGNMENT_EPS = 1e-6  # ε of the hierarchy map's query shares


def class_scores(mask_cls: Tensor, mask_logits: Tensor) -> Tensor:
    """Mask2Former's per-pixel class scores: ``mask_cls [Q, K+1]`` logits (no-object last) and
    ``mask_logits [Q, h, w]`` -> ``[K, h, w]``, ``Σ_q softmax(z_q)_k σ(m_q)``."""
    prob = mask_cls.float().softmax(-1)[:, :-1]  # [Q, K]
    q, h, w = mask_logits.shape
    return (prob.t() @ mask_logits.float().sigmoid().reshape(q, h * w)).reshape(-1, h, w)


def low_resolution_map(kind: str, mask_cls: Tensor, mask_logits: Tensor, unknown: QuerySelection | None) -> Tensor:
    """One image's dense map ``kind`` (:data:`DENSE_MAPS`) at the mask resolution, ``[1, h, w]``
    in ``[0, 1]``, at fixed shapes (no data-dependent shapes or branches: exportable).

    Args:
        mask_cls: ``[Q, K+1]`` class logits; mask_logits: ``[Q, h, w]``.
        unknown: the image's ``[Q]`` unknown selection (``dense``, ``hierarchy``; for
            ``hierarchy`` the hierarchy mining's, whose ``rank`` is the mining score ``s``);
            ``None`` (closed mode): those two maps are 0.
    """
    if kind in CLASS_SCORE_MAPS:
        sem = class_scores(mask_cls, mask_logits)  # [K, h, w]
        if kind == "rba":
            return torch.exp(-sem.tanh().sum(0, keepdim=True))
        if kind == "max_softmax":
            return 1.0 - sem.softmax(0).amax(0, keepdim=True)
        return torch.exp(-sem.amax(0, keepdim=True))
    if unknown is None:  # closed mode: no candidate anywhere
        return mask_logits.new_zeros((1, *mask_logits.shape[-2:]), dtype=torch.float32)
    candidates = unknown.uncapped_keep[:, None, None]
    prob = mask_logits.float().sigmoid()
    if kind == "dense":
        # queries outside the candidates contribute 0, below any candidate's value
        value = prob * unknown.scores.float().clamp(0, 1)[:, None, None]
        return torch.where(candidates, value, 0.0).amax(0, keepdim=True).clamp(0, 1)
    if kind == "hierarchy":
        if unknown.rank is None:
            raise ValueError("the 'hierarchy' anomaly map needs the hierarchy mining's scores "
                             "(MODEL.HYP2FORMER.MINING.MODE hierarchy)")
        evidence = torch.where(unknown.uncapped_keep, 1.0 - torch.exp(-unknown.rank.float().clamp_min(0)), 0.0)
        share = prob * (1.0 - mask_cls.float().softmax(-1)[:, -1])[:, None, None]  # [Q, h, w]
        total = (share * evidence[:, None, None]).sum(0, keepdim=True)
        return (total / (share.sum(0, keepdim=True) + ASSIGNMENT_EPS)).clamp(0, 1)
    raise ValueError(f"unknown dense anomaly map {kind!r}; one of {DENSE_MAPS}")


def dense_map(kind: str, mask_cls: Tensor, mask_logits: Tensor, unknown: QuerySelection | None,
              padded_hw: tuple[int, int], image_hw: tuple[int, int], out_hw: tuple[int, int],
              always_resize: bool = False) -> Tensor:
    """:func:`low_resolution_map` at the output, ``[H_out, W_out]`` float32 in ``[0, 1]``,
    resized as the masks are (:func:`~.resize.masks_at_output`; ``always_resize`` for exporters)."""
    low = low_resolution_map(kind, mask_cls, mask_logits, unknown)
    return masks_at_output(low, padded_hw, image_hw, out_hw, always_resize=always_resize)[0].clamp(0, 1)


def segment_map(masks: ImageMasks, unknown: QuerySelection | None, panoptic: tuple[Tensor, list[dict]]) -> Tensor:
    """The ``segment`` map of one image: on each pixel of an unknown segment, the competition
    value of the segment's query there, ``c_q · σ(mask logit)``; 0 elsewhere. It upsamples the
    unknown segments' masks only."""
    out = torch.zeros(tuple(masks.out_hw), dtype=torch.float32, device=masks.low.device)
    if unknown is None:
        return out
    pan, infos = panoptic
    segs = [s for s in infos if s.get("unknown")]
    if not segs:
        return out
    scores = unknown.scores.float().clamp(0, 1)
    q = torch.tensor([s["query"] for s in segs], dtype=torch.long, device=masks.low.device)
    values = masks.at_output(q).float().sigmoid_().mul_(scores[q][:, None, None])
    for i, s in enumerate(segs):
        where = pan == s["id"]
        out[where] = values[i][where]
    return out
