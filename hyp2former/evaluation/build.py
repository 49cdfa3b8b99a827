"""Evaluator registry: ``MetadataCatalog.get(name).evaluator_type`` -> evaluator builder."""

from __future__ import annotations

import os

from detectron2.data import MetadataCatalog
from detectron2.evaluation import DatasetEvaluator
from detectron2.utils.registry import Registry

from .open_set_panoptic import OpenSetPanopticEvaluator

__all__ = ["HYP2FORMER_EVALUATOR_REGISTRY", "build_evaluator"]

HYP2FORMER_EVALUATOR_REGISTRY = Registry("HYP2FORMER_EVALUATOR")
HYP2FORMER_EVALUATOR_REGISTRY.__doc__ = """
Evaluator builders keyed by a dataset's metadata ``evaluator_type`` (the function name). A registered function is
called as ``fn(cfg, dataset_name, output_dir)`` and returns a ``DatasetEvaluator``.
"""


@HYP2FORMER_EVALUATOR_REGISTRY.register()
def hyp2former_panoptic(cfg, dataset_name: str, output_dir: str | None) -> DatasetEvaluator:
    """PQ/SQ/RQ of known things, known stuff, all known and ``unknown`` (panopticapi's
    definitions), plus unknown recall per held-out class."""
    b = cfg.TEST.BOOTSTRAP
    predictions = cfg.TEST.PREDICTIONS_DIR
    return OpenSetPanopticEvaluator(dataset_name, output_dir, mining_mode=cfg.MODEL.HYP2FORMER.MINING.MODE,
                                    bootstrap=b.RESAMPLES, bootstrap_seed=b.SEED, ci=b.CI,
                                    predictions_dir=os.path.join(predictions, dataset_name) if predictions else None)


@HYP2FORMER_EVALUATOR_REGISTRY.register()
def cityscapes_panoptic_seg(cfg, dataset_name: str, output_dir: str | None) -> DatasetEvaluator:
    """detectron2's own Cityscapes panoptic datasets: the same PQ evaluation."""
    return hyp2former_panoptic(cfg, dataset_name, output_dir)


def build_evaluator(cfg, dataset_name: str, output_dir: str | None = None) -> DatasetEvaluator:
    """The evaluator registered for the dataset's ``evaluator_type``."""
    meta = MetadataCatalog.get(dataset_name)
    kind = getattr(meta, "evaluator_type", None)
    if kind is None:
        raise KeyError(f"dataset {dataset_name!r} has no metadata 'evaluator_type'")
    if output_dir is None:
        output_dir = os.path.join(cfg.OUTPUT_DIR, "inference", dataset_name)
    return HYP2FORMER_EVALUATOR_REGISTRY.get(kind)(cfg, dataset_name, output_dir)
