"""The unknown-mining stage of the pipeline: the registered inference hook, with the two opt-in
extensions (:mod:`.extensions`) as its options.

In order, on a batch: known-side rejection (option) takes uncertain known things out of the
known selection; the hook selects the unknown queries among the rest; the mask-quality term
(option) rescores and filters them. Nothing here sees masks at output resolution.
"""

from __future__ import annotations

from torch import Tensor, nn

from .extensions import KnownRejection, MaskQualityTerm, build_mining_extensions
from .hooks import ClosedWorld, build_inference_hook
from .selection import QuerySelection

__all__ = ["UnknownMining"]


class UnknownMining(nn.Module):
    """The inference hook and its options.

    Args:
        hook: a registered inference hook (:data:`~.hooks.HYP2FORMER_INFERENCE_HOOK_REGISTRY`);
            ``None`` or :class:`~.hooks.ClosedWorld`: no unknowns.
        known_rejection: opt-in, not the paper's; applied to the known selection first.
        mask_quality: opt-in, not the paper's; applied to the hook's selection.
        hyperbolic: whether the model has the hyperbolic branch (query-proxy distances exist).
    """

    def __init__(self, hook: nn.Module | None = None, known_rejection: KnownRejection | None = None,
                 mask_quality: MaskQualityTerm | None = None, hyperbolic: bool = False) -> None:
        super().__init__()
        self.hook = hook
        self.known_rejection = known_rejection
        self.mask_quality = mask_quality
        if getattr(hook, "needs_distances", False) and not hyperbolic:
            raise ValueError("this inference hook needs the hyperbolic branch (MODEL.HYP2FORMER.HYPERBOLIC_ON)")
        if (known_rejection is not None or mask_quality is not None) and not self.finds_unknowns:
            raise ValueError("the mining extensions (known rejection, mask-quality term) need an inference hook "
                             "that finds unknowns")
        if known_rejection is not None and known_rejection.needs_distances and not hyperbolic:
            raise ValueError("known rejection by leaf distance needs the hyperbolic branch")

    @classmethod
    def from_config(cls, cfg, hierarchy, unknown_id: int | None, thing_ids: list[int]) -> UnknownMining:
        """``MODEL.HYP2FORMER.MINING.*``: the hook of ``MODE`` and the extensions turned on."""
        hook = build_inference_hook(cfg, hierarchy, unknown_id)
        rejection, mask_term = build_mining_extensions(cfg, thing_ids, cfg.MODEL.SEM_SEG_HEAD.NUM_CLASSES,
                                                       hierarchy is not None)
        return cls(hook, rejection, mask_term, hyperbolic=hierarchy is not None)

    @property
    def needs_distances(self) -> bool:
        """Whether the hook or an option reads the query-proxy distances."""
        return bool(getattr(self.hook, "needs_distances", False)) or (
            self.known_rejection is not None and self.known_rejection.needs_distances)

    @property
    def finds_unknowns(self) -> bool:
        return self.hook is not None and not isinstance(self.hook, ClosedWorld)

    def forward(self, pred_logits: Tensor, known: QuerySelection, pred_masks: Tensor,
                distances: Tensor | None) -> tuple[QuerySelection, QuerySelection | None]:
        """
        Args:
            pred_logits: ``[B, Q, K+1]`` class logits.
            known: the ``[B, Q]`` known selection (the object-mask threshold's).
            pred_masks: ``[B, Q, h, w]`` low-resolution mask logits (the mask-quality term's).
            distances: ``[B, Q, P]`` query-proxy distances, or ``None`` without the hyperbolic branch.

        Returns:
            The known selection (without the rejected queries) and the unknown selection (or
            ``None``), both ``[B, Q]``.
        """
        if self.known_rejection is not None:
            known = self.known_rejection(pred_logits, known, distances)
        if self.hook is None:
            return known, None
        unknown = self.hook(pred_logits, known.keep, distances)
        if unknown is not None and self.mask_quality is not None:
            unknown = self.mask_quality(unknown, pred_masks)
        return known, unknown
