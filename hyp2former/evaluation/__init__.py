"""Evaluators, chosen per dataset by its metadata ``evaluator_type``: detectron2's side of the
evaluation core :mod:`hyp2former_eval` (``PQStat`` / ``pq_image`` re-exported from it)."""

from hyp2former_eval.pq import PQStat, pq_image

from .build import HYP2FORMER_EVALUATOR_REGISTRY, build_evaluator
from .open_set_panoptic import OpenSetPanopticEvaluator, delta_pq

__all__ = ["HYP2FORMER_EVALUATOR_REGISTRY", "OpenSetPanopticEvaluator", "PQStat", "build_evaluator",
           "delta_pq", "pq_image"]
