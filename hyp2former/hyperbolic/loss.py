"""Hierarchical proxy-anchor loss ``L_hyp`` (paper Eq. for L_hyp, batch form of the supplement).

For an embedding ``x`` with node label ``y`` (a leaf, or ``ignored``), positives are ``y`` and its
ancestors (the root excluded by default: it is positive for everyone and carries no signal),
negatives are every other node; ``s = -d``. Batch form (Proxy Anchor's normalisation)::

    L = 1/|P+| Σ_{p∈P+} softplus(logsumexp_{x∈X+_p}(-α_p (s(x,p) - δ)))
      + 1/|P-| Σ_{p∈P-} softplus(logsumexp_{x∈X-_p}( α_p (s(x,p) + δ)))

with ``P+`` (``P-``) the proxies positive (negative) for at least one sample of the batch, and
``α_p = α_leaf`` for level-0 proxies, ``α_anc`` otherwise. ``log(1 + Σ exp z)`` is computed as
``softplus(logsumexp z)``.

Leaf-only ablation (``L_leaf`` without ``L_ancestor``): the proxy set is the learnable proxies
(leaves and ``ignored``); positive = the sample's own proxy, negatives = the other learnable
proxies; ancestor proxies take no part.

With several processes the batch is the union of the ranks' batches: the samples are gathered
from every rank (``hyp2former.distributed.all_gather_rows``, gradients back to their owner), so
``W`` processes compute the one-process loss of their union.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from ..distributed import all_gather_rows
from .hierarchy import Hierarchy
from .lorentz import pairwise_dist

__all__ = ["hierarchical_proxy_anchor_loss", "HierarchicalProxyAnchorLoss", "MASK_FILL", "stacked_proxy_anchor_loss"]

MASK_FILL = -1e30  # stands for -inf in masked logsumexp (finite: no NaN gradients)


def stacked_proxy_anchor_loss(
    emb: Tensor,
    labels: Tensor,
    proxies: Tensor,
    positive: Tensor,
    negative: Tensor,
    alpha: Tensor,
    delta: float,
    c: float | Tensor,
) -> tuple[Tensor, Tensor]:
    """:func:`hierarchical_proxy_anchor_loss` of ``S`` batches at once (the decoder's stages):
    ``emb [S, N, D]``, ``labels [S, N]`` -> positive and negative terms ``[S]``, each batch's
    own (its log-sum-exps run over its ``N`` samples only; 0 with a gradient path when ``N ==
    0``). One distance computation and one log-sum-exp for all stages instead of one per stage."""
    st, n, d = emb.shape
    if n == 0:
        zero = (proxies.sum() * 0.0 + emb.sum() * 0.0).expand(st)
        return zero, zero
    with torch.autocast(device_type=emb.device.type, enabled=False):
        s = -pairwise_dist(emb.float().reshape(st * n, d), proxies.float(), c).reshape(st, n, -1)  # [S, N, P]
        pos = positive[labels]  # [S, N, P]
        neg = negative[labels]
        a = alpha.float()
        z_pos = (-a * (s - delta)).masked_fill(~pos, MASK_FILL)
        z_neg = (a * (s + delta)).masked_fill(~neg, MASK_FILL)
        has_pos, has_neg = pos.any(1), neg.any(1)  # [S, P]
        lse_pos = F.softplus(torch.logsumexp(z_pos, 1)) * has_pos
        lse_neg = F.softplus(torch.logsumexp(z_neg, 1)) * has_neg
        pos_term = lse_pos.sum(1) / has_pos.sum(1).clamp_min(1)
        neg_term = lse_neg.sum(1) / has_neg.sum(1).clamp_min(1)
        return pos_term, neg_term


def hierarchical_proxy_anchor_loss(
    emb: Tensor,
    labels: Tensor,
    proxies: Tensor,
    positive: Tensor,
    negative: Tensor,
    alpha: Tensor,
    delta: float,
    c: float | Tensor,
    return_terms: bool = False,
) -> Tensor | tuple[Tensor, Tensor]:
    """Batch ``L_hyp`` (``return_terms``: its positive and negative terms, which sum to it).

    Args:
        emb: ``[N, D]`` embeddings (space components).
        labels: ``[N]`` long node labels.
        proxies: ``[P, D]`` all node proxies.
        positive / negative: ``[P, P]`` bool, row ``y``: which proxies are positive / negative
            for label ``y`` (disjoint; a proxy in neither row takes no part).
        alpha: ``[P]`` per-proxy scale.
        delta: margin.
        c: curvature.

    Returns:
        Scalar loss (0 with a gradient path when ``N == 0``).
    """
    pos, neg = stacked_proxy_anchor_loss(emb[None], labels[None], proxies, positive, negative, alpha, delta, c)
    return (pos[0], neg[0]) if return_terms else pos[0] + neg[0]


class HierarchicalProxyAnchorLoss(nn.Module):
    """``L_hyp`` as a criterion extra loss for every decoder stage.

    Called as ``loss(stage, targets, indices, num_masks)``; ``stage`` must hold ``hyp_embed``
    ``[B, Q, D]``, ``hyp_proxies`` ``[P, D]`` and ``hyp_curvature``. Matched queries take their GT
    class's node, unmatched ones ``ignored`` (when ``use_ignored``), else they are skipped.

    Args:
        hierarchy: node structure (node ``i < K`` is class ``i``).
        alpha_leaf, alpha_anc, delta: loss constants.
        leaf_only: the ablation without ancestor terms.
        exclude_root: drop the root from positives and negatives.
        use_ignored: unmatched queries are samples of ``ignored``.
    """

    def __init__(
        self,
        hierarchy: Hierarchy,
        alpha_leaf: float = 5.0,
        alpha_anc: float = 2.5,
        delta: float = 0.5,
        leaf_only: bool = False,
        exclude_root: bool = True,
        use_ignored: bool = True,
    ) -> None:
        super().__init__()
        if alpha_leaf <= 0 or alpha_anc <= 0:
            raise ValueError(f"alpha_leaf and alpha_anc must be > 0, got {alpha_leaf}, {alpha_anc}")
        if delta < 0:
            raise ValueError(f"delta must be >= 0, got {delta}")
        h = hierarchy
        n = h.num_nodes
        if leaf_only:
            pos = torch.eye(n, dtype=torch.bool)
            part = h.learnable.clone()
        else:
            pos = h.ancestors.clone()
            part = torch.ones(n, dtype=torch.bool)
            if exclude_root:
                part[h.root] = False
        pos &= part[None, :]
        neg = ~pos & part[None, :]
        alpha = torch.where(h.level == 0, torch.tensor(alpha_leaf), torch.tensor(alpha_anc))
        self.register_buffer("positive", pos, persistent=False)
        self.register_buffer("negative", neg, persistent=False)
        self.register_buffer("alpha", alpha.float(), persistent=False)
        self.delta = delta
        self.num_classes = h.num_classes
        self.ignored = h.ignored
        self.use_ignored = use_ignored
        # Detached (positive, negative) terms of each call since the last clear_diagnostics(),
        # in call order (final stage, then the auxiliary ones): named in non-finite loss errors.
        self.last_terms: list[tuple[Tensor, Tensor]] = []

    def clear_diagnostics(self) -> None:
        self.last_terms = []

    def node_labels(self, num_queries: int, targets: list[dict], indices) -> tuple[Tensor, Tensor]:
        """Per image-query node labels ``[B, Q]`` and the mask of queries that take part."""
        b = len(targets)
        dev = self.alpha.device
        labels = torch.full((b, num_queries), self.ignored, dtype=torch.long, device=dev)
        for i, ((src, tgt), t) in enumerate(zip(indices, targets)):
            labels[i, src.to(dev)] = t["labels"].to(dev)[tgt.to(dev)]
        if self.use_ignored:
            valid = torch.ones_like(labels, dtype=torch.bool)
        else:
            valid = labels != self.ignored
        bad = (labels >= self.num_classes) & (labels != self.ignored)
        if bool(bad.any()):
            raise ValueError("a GT label is not a known class of the hierarchy")
        return labels, valid

    def stages_forward(self, stages: list[dict], targets: list[dict], indices: list, num_masks: float
                       ) -> list[dict[str, Tensor]] | None:
        """:meth:`forward` of every stage at once (``indices``: each stage's matching): one
        ``{"loss_hyp": ...}`` per stage, the values of calling :meth:`forward` stage by stage.
        ``None`` when the stages' sample counts differ (then the caller calls :meth:`forward`
        per stage)."""
        emb = stages[0].get("hyp_embed_stages")  # the branch's one tensor of all stages, if it is that
        if emb is None or emb.shape[0] != len(stages):
            emb = torch.stack([s["hyp_embed"] for s in stages])  # [S, B, Q, D]
        lv = [self.node_labels(emb.shape[2], targets, ind) for ind in indices]
        labels, valid = torch.stack([x[0] for x in lv]), torch.stack([x[1] for x in lv])  # [S, B, Q]
        counts = valid.flatten(1).sum(1)
        if not bool((counts == counts[0]).all()):
            return None
        st, d = emb.shape[0], emb.shape[-1]
        samples = emb[valid].reshape(st, -1, d).float()  # [S, N, D]: each stage's valid queries in order
        sample_labels = labels[valid].reshape(st, -1)
        # the batch of every rank, as forward gathers it: rows are samples, one column per stage
        samples = all_gather_rows(samples.transpose(0, 1).contiguous()).transpose(0, 1)
        sample_labels = all_gather_rows(sample_labels.t().contiguous()).t()
        pos, neg = stacked_proxy_anchor_loss(samples, sample_labels, stages[0]["hyp_proxies"], self.positive,
                                             self.negative, self.alpha, self.delta, stages[0]["hyp_curvature"])
        for p, n in zip(pos.detach(), neg.detach()):
            self.last_terms.append((p, n))
        return [{"loss_hyp": loss} for loss in (pos + neg).unbind(0)]

    def forward(self, stage: dict, targets: list[dict], indices, num_masks: float) -> dict[str, Tensor]:
        emb = stage["hyp_embed"]
        labels, valid = self.node_labels(emb.shape[1], targets, indices)
        # The proxy terms are log-sum-exps over the batch: over the union of all ranks' batches
        # (gathered with gradients), the loss each rank computes is the one-process loss.
        samples, sample_labels = all_gather_rows(emb[valid].float()), all_gather_rows(labels[valid])
        pos, neg = hierarchical_proxy_anchor_loss(
            samples, sample_labels, stage["hyp_proxies"], self.positive, self.negative,
            self.alpha, self.delta, stage["hyp_curvature"], return_terms=True,
        )
        self.last_terms.append((pos.detach(), neg.detach()))
        return {"loss_hyp": pos + neg}
