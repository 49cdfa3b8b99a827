"""PQ of an exported model beside the eager model's, through the evaluator, on a registered
dataset (``tools/export_model.py --verify-dataset``)."""

from __future__ import annotations

import logging
from pathlib import Path

import torch
from detectron2.data import DatasetCatalog, MetadataCatalog

from hyp2former_eval.score import evaluate_files

from ..evaluation.export import write_predictions
from ..model_zoo.regression import open_world_gt

__all__ = ["KEYS", "compare_pq", "runtime_predictions"]

logger = logging.getLogger(__name__)

KEYS = ("PQ", "SQ", "RQ", "PQ_th", "PQ_st", "PQ_known", "PQ_known_th", "PQ_known_st", "PQ_unk", "SQ_unk", "RQ_unk",
        "PQ_unk_within", "PQ_unk_outside", "PQ_all")


def runtime_predictions(export_dir: str | Path, dataset: str, out: str | Path) -> tuple[Path, Path]:
    """Run the export in ``export_dir`` over ``dataset`` and write its prediction files to ``out``
    (as :func:`~hyp2former.evaluation.export.write_predictions` does for the eager model).
    Returns the JSON path and the PNG folder."""
    import cv2

    from hyp2former_runtime import PanopticRuntime
    from hyp2former_runtime.predictions import PredictionWriter

    runtime = PanopticRuntime(export_dir)
    writer = PredictionWriter(out, runtime.dataset_ids())
    records = DatasetCatalog.get(dataset)
    for i, rec in enumerate(records, 1):
        result = runtime(cv2.imread(rec["file_name"], cv2.IMREAD_COLOR))
        writer.add(rec["image_id"], rec["file_name"], result["panoptic_seg"], result["segments_info"])
        if i % 50 == 0 or i == len(records):
            logger.info("runtime: %d/%d images of %s", i, len(records), dataset)
    return writer.write(), writer.png_dir


def compare_pq(model: torch.nn.Module, cfg, export_dir: str | Path, dataset: str, work: str | Path) -> dict:
    """Score the eager ``model`` and the export in ``export_dir`` on ``dataset`` with the same
    evaluator: ``{"dataset", "open_world", "eager": {...}, "exported": {...}, "max_abs_diff"}``
    (percent; open-world scoring where the model mines unknowns)."""
    work = Path(work)
    meta = MetadataCatalog.get(dataset)
    open_world = cfg.MODEL.HYP2FORMER.MINING.MODE != "closed"
    gt = open_world_gt(meta, work / "gt.json") if open_world else meta.panoptic_json
    unknown = "unknown" if open_world else None
    reports = {}
    eager_json, eager_png = write_predictions(model, cfg, dataset, work / "eager")
    reports["eager"] = evaluate_files(gt, meta.panoptic_root, eager_json, eager_png, unknown=unknown, workers=0)
    rt_json, rt_png = runtime_predictions(export_dir, dataset, work / "exported")
    reports["exported"] = evaluate_files(gt, meta.panoptic_root, rt_json, rt_png, unknown=unknown, workers=0)
    pick = {k: {m: v for m, v in r["percent"].items() if m in KEYS} for k, r in reports.items()}
    diff = max(abs(pick["eager"][m] - pick["exported"][m]) for m in pick["eager"] if m in pick["exported"])
    return {"dataset": dataset, "images": len(DatasetCatalog.get(dataset)), "open_world": open_world, **pick,
            "max_abs_diff": diff}
