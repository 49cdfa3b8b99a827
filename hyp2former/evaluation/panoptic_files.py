"""Open-set PQ of prediction files against GT files, both in COCO panoptic format.

No model, no detectron2 catalog: a GT JSON + PNG folder and a prediction JSON + PNG folder,
dataset category ids on both sides, the ``unknown`` category named or given by id. Images are
read one at a time (streaming) and scored in worker processes, each accumulating its share;
the shares are added up (:class:`~.open_set_report.OpenSetAccumulator` is additive).

Held-out classes (for the per-class unknown recall) come from the GT JSON's optional
``held_out_categories`` list (``id``, ``name``, optional ``kind``: ``within`` / ``outside``),
written by the ``shapes_ow`` generator; GT unknown segments point at them through
``original_category_id``. Clutter stuff classes: categories with ``"clutter": true``.
"""

from __future__ import annotations

import json
import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import cv2
import numpy as np

from .open_set_report import OpenSetAccumulator, OpenSetSpec

__all__ = ["PanopticFilesError", "evaluate_files", "read_id_png"]


class PanopticFilesError(ValueError):
    """The GT or prediction files are inconsistent; the message names the file."""


def read_id_png(path: str | os.PathLike) -> np.ndarray:
    """COCO panoptic PNG -> segment ids ``[H, W]`` int64 (``R + 256 G + 256² B``)."""
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise PanopticFilesError(f"could not read panoptic PNG {path}")
    ids = bgr[..., 0].astype(np.int64) << 16
    ids |= bgr[..., 1].astype(np.int64) << 8
    ids |= bgr[..., 2]
    return ids


def _load_json(path: str | os.PathLike, what: str) -> dict:
    try:
        with open(path) as f:
            return json.load(f)
    except FileNotFoundError as e:
        raise PanopticFilesError(f"{what} JSON {path} does not exist") from e
    except json.JSONDecodeError as e:
        raise PanopticFilesError(f"{what} JSON {path} is not valid JSON: {e}") from e


def _spec(gt: dict, unknown: int | str | None) -> OpenSetSpec:
    if "categories" not in gt:
        raise PanopticFilesError("GT JSON has no 'categories' list")
    held = gt.get("held_out_categories", [])
    return OpenSetSpec.from_categories(
        gt["categories"], unknown=unknown,
        held_out={int(c["id"]): c["name"] for c in held},
        held_out_kinds={int(c["id"]): c["kind"] for c in held if "kind" in c},
        clutter=[int(c["id"]) for c in gt["categories"] if c.get("clutter")],
    )


def _score(args: tuple) -> OpenSetAccumulator:
    spec, pairs = args
    acc = OpenSetAccumulator(spec)
    for gt_png, gt_segs, pred_png, pred_segs in pairs:
        gt_ids, pred_ids = read_id_png(gt_png), read_id_png(pred_png)
        try:
            acc.add(gt_ids, gt_segs, pred_ids, pred_segs)
        except ValueError as e:
            raise PanopticFilesError(f"{pred_png} against {gt_png}: {e}") from e
    return acc


def evaluate_files(
    gt_json: str | os.PathLike, gt_folder: str | os.PathLike, pred_json: str | os.PathLike,
    pred_folder: str | os.PathLike, unknown: int | str | None = "unknown", workers: int | None = None,
    subset: bool = False, chunk: int = 16,
) -> dict:
    """The open-set report (:meth:`OpenSetAccumulator.report`) of predictions against GT.

    Args:
        gt_json, gt_folder: GT in COCO panoptic format.
        pred_json, pred_folder: predictions in the same format (``annotations`` with
            ``image_id``, ``file_name`` and ``segments_info``; dataset category ids).
        unknown: the ``unknown`` category, by name or id; ``None``: a closed-world split.
        workers: processes (default: all cores; 0 or 1: in this process).
        subset: score only the GT images that have a prediction (default: every GT image
            must have one, as in panopticapi).
        chunk: images per task given to a worker.

    Raises:
        PanopticFilesError: missing or unreadable files, predictions for unknown images, a
            GT image without prediction (unless ``subset``), or ids inconsistent with a PNG.
    """
    gt = _load_json(gt_json, "GT")
    pred = _load_json(pred_json, "prediction")
    spec = _spec(gt, unknown)
    known_cats = spec.known | ({spec.unknown} if spec.unknown is not None else set())
    preds = {a["image_id"]: a for a in pred.get("annotations", [])}
    gt_anns = {a["image_id"]: a for a in gt["annotations"]}
    stray = sorted(set(preds) - set(gt_anns))
    if stray:
        raise PanopticFilesError(f"{pred_json}: predictions for images not in the GT: {stray[:5]}")
    pairs = []
    for image_id, ga in gt_anns.items():
        pa = preds.get(image_id)
        if pa is None:
            if subset:
                continue
            raise PanopticFilesError(f"{pred_json}: no prediction for GT image {image_id} ({ga['file_name']}); "
                                     "pass subset=True (--subset) to score only the predicted images")
        bad = sorted({s["category_id"] for s in pa["segments_info"]} - known_cats)
        if bad:
            raise PanopticFilesError(f"{pred_json}: image {image_id} predicts categories {bad} that the GT "
                                     f"categories lack")
        pairs.append((str(Path(gt_folder) / ga["file_name"]), ga["segments_info"],
                      str(Path(pred_folder) / pa["file_name"]), pa["segments_info"]))
    for gp, _, pp, _ in pairs[:1]:
        for p in (gp, pp):
            if not Path(p).is_file():
                raise PanopticFilesError(f"panoptic PNG {p} does not exist")
    tasks = [(spec, pairs[i:i + chunk]) for i in range(0, len(pairs), chunk)]
    if workers is None:
        workers = os.cpu_count() or 1
    total = OpenSetAccumulator(spec)
    if workers <= 1 or len(tasks) <= 1:
        for t in tasks:
            total += _score(t)
    else:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            for acc in pool.map(_score, tasks):
                total += acc
    report = total.report()
    report["inputs"] = {"gt_json": str(gt_json), "pred_json": str(pred_json), "unknown_category": spec.unknown}
    return report
