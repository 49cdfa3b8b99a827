"""Evaluators, chosen per dataset by its metadata ``evaluator_type``."""

from .build import HYP2FORMER_EVALUATOR_REGISTRY, build_evaluator
from .open_set_panoptic import OpenSetPanopticEvaluator, delta_pq
from .pq import PQStat, pq_image

__all__ = ["HYP2FORMER_EVALUATOR_REGISTRY", "OpenSetPanopticEvaluator", "PQStat", "build_evaluator",
           "delta_pq", "pq_image"]
