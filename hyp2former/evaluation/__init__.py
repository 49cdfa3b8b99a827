"""Evaluators, chosen per dataset by its metadata ``evaluator_type``."""

from .build import HYP2FORMER_EVALUATOR_REGISTRY, build_evaluator

__all__ = ["HYP2FORMER_EVALUATOR_REGISTRY", "build_evaluator"]
