"""Open-set PQ of prediction files against GT files, both in COCO panoptic format: the files
read (:mod:`.files`), then each image's sums (:class:`~.open_set.OpenSetAccumulator`, in worker
processes), then the report (:func:`evaluate_files`; its intervals :mod:`.bootstrap`'s).

No model, no detectron2 catalog: a GT JSON + PNG folder and a prediction JSON + PNG folder,
dataset category ids on both sides, the ``unknown`` category named or given by id. Images are
read one at a time (streaming) and scored in worker processes, each accumulating its share;
the shares are added up (the accumulator is additive). Per image the work
is the two PNG decodes, one table lookup per pixel and map, and one ``bincount``
(:func:`~.pq.overlaps`); the GT is held to :func:`~.ground_truth.check_ground_truth`.

Held-out classes (for the per-class unknown recall) come from the GT JSON's optional
``held_out_categories`` list (``id``, ``name``, optional ``kind``: ``within`` / ``outside``),
written by the ``shapes_ow`` generator; GT unknown segments point at them through
``original_category_id``. Clutter stuff classes: categories with ``"clutter": true``.

With ``anomaly`` (:class:`AnomalyFiles`), SegmentMeIfYouCan's metrics of the same images
(:mod:`.anomaly`): components from the predicted ``unknown`` segments and, with a folder of
anomaly maps (one grayscale PNG per prediction, of the prediction PNG's file name: 16-bit, score
= the float16 whose bit pattern the value is, the benchmark's precision; or 8-bit, value / 255;
:func:`~.files.write_anomaly_png` writes them), the pixel
metrics and the thresholded map's components.
"""

from __future__ import annotations

import os
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

from hyp2former_runtime.image_ids import frame_key

from .anomaly import OBSTACLE_TRACK, AnomalyAccumulator, ComponentRules
from .bootstrap import Bootstrap, interval_report
from .files import load_json, read_annotations, read_anomaly_png, read_id_png
from .ground_truth import PanopticFilesError, check_ground_truth
from .open_set import OpenSetAccumulator, OpenSetSpec

__all__ = ["AnomalyFiles", "evaluate_files", "score_files"]


@dataclass(frozen=True)
class AnomalyFiles:
    """What the anomaly metrics of a file evaluation read: ``maps`` (a folder of anomaly-map
    PNGs named as the prediction PNGs; ``None``: components from the unknown segments only)
    and the component ``rules`` (default the obstacle track's)."""

    maps: str | None = None
    rules: ComponentRules = OBSTACLE_TRACK


def _spec(gt: dict, gt_json: str | os.PathLike, unknown: int | str | None, require_unknown: bool) -> OpenSetSpec:
    cats = gt.get("categories")
    if not isinstance(cats, list) or not cats:
        raise PanopticFilesError(f"GT JSON {gt_json} has no 'categories' list")
    for i, c in enumerate(cats):
        missing = [f for f in ("id", "name", "isthing") if not isinstance(c, dict) or f not in c]
        if missing:
            raise PanopticFilesError(f"GT JSON {gt_json}: categories[{i}] has no {', '.join(map(repr, missing))}")
    names = {int(c["id"]): c["name"] for c in cats}
    if require_unknown and unknown is not None and unknown not in (set(names) if isinstance(unknown, int)
                                                                   else set(names.values())):
        raise PanopticFilesError(f"GT JSON {gt_json}: no category {'id' if isinstance(unknown, int) else 'named'} "
                                 f"{unknown!r} for --unknown (categories: {sorted(names.items())[:8]} ...; "
                                 "'none' scores a closed-world split)")
    held = gt.get("held_out_categories", [])
    try:
        return OpenSetSpec.from_categories(
            cats, unknown=unknown,
            held_out={int(c["id"]): c["name"] for c in held},
            held_out_kinds={int(c["id"]): c["kind"] for c in held if "kind" in c},
            clutter=[int(c["id"]) for c in cats if c.get("clutter")],
        )
    except (ValueError, KeyError, TypeError) as e:
        raise PanopticFilesError(f"GT JSON {gt_json}: {e}") from e


def _stray_message(stray: list, preds: dict, gt: dict, gt_anns: dict, pred_json, gt_json) -> str:
    """Predictions for image ids the GT lacks: where their file names are the GT's images (ids
    written as file stems, e.g. by the runtime without ``--gt-json``), say so and name the fix;
    images are never paired by file name here."""
    keys = {frame_key(str(img.get("file_name", ""))) for img in gt.get("images", []) if isinstance(img, dict)}
    keys |= {frame_key(str(a["file_name"])) for a in gt_anns.values()} | {str(i) for i in gt_anns}
    named = [i for i in stray if frame_key(str(preds[i]["file_name"])) in keys or frame_key(str(i)) in keys]
    if named:
        return (f"{pred_json}: its image ids ({stray[:3]}) are not the GT's, but {len(named)} of the {len(stray)} "
                f"name GT images by file: write the dataset's ids with python -m hyp2former_runtime ... --gt-json "
                f"{gt_json} (or set each prediction's image_id to the GT's)")
    return f"{pred_json}: predictions for images not in the GT: {stray[:5]}"


def _score(args: tuple) -> OpenSetAccumulator:
    spec, pairs, anomaly = args
    acc = OpenSetAccumulator(spec, None if anomaly is None else AnomalyAccumulator(anomaly.rules))
    categories = spec.categories
    for gt_png, gt_segs, pred_png, pred_segs, where, size, image_id in pairs:
        gt_ids, pred_ids = read_id_png(gt_png), read_id_png(pred_png)
        amap = None
        if anomaly is not None and anomaly.maps is not None and acc.anomaly is not None:
            amap = read_anomaly_png(Path(anomaly.maps) / Path(pred_png).name)
            if amap.shape != gt_ids.shape:
                raise PanopticFilesError(f"{where}: the anomaly map {Path(anomaly.maps) / Path(pred_png).name} is "
                                         f"{amap.shape[1]}x{amap.shape[0]}, the GT PNG {gt_ids.shape[1]}x"
                                         f"{gt_ids.shape[0]}")
        check = {"png": gt_png, "where": where, "size": size, "categories": categories}
        if pred_ids.shape != gt_ids.shape:
            check_ground_truth(gt_ids.shape, gt_segs, **check)  # the GT's own size is named first
            raise PanopticFilesError(f"{where}: the prediction PNG {pred_png} is {pred_ids.shape[1]}x"
                                     f"{pred_ids.shape[0]}, the GT PNG {gt_png} {gt_ids.shape[1]}x"
                                     f"{gt_ids.shape[0]} (width x height)")
        try:
            acc.add(gt_ids, gt_segs, pred_ids, pred_segs, image_id=image_id, gt_check=check, anomaly_map=amap)
        except PanopticFilesError:
            raise
        except ValueError as e:
            raise PanopticFilesError(f"{pred_png} against {gt_png}: {e}") from e
    return acc


def evaluate_files(
    gt_json: str | os.PathLike, gt_folder: str | os.PathLike, pred_json: str | os.PathLike,
    pred_folder: str | os.PathLike, unknown: int | str | None = "unknown", workers: int | None = None,
    subset: bool = False, chunk: int = 16, require_unknown: bool = False, bootstrap: Bootstrap | None = None,
    anomaly: AnomalyFiles | None = None,
) -> dict:
    """The open-set report (:meth:`OpenSetAccumulator.report`) of predictions against GT, with
    ``bootstrap``'s intervals where one is given; the arguments are :func:`score_files`'."""
    acc, inputs = score_files(gt_json, gt_folder, pred_json, pred_folder, unknown, workers, subset, chunk,
                              require_unknown, anomaly)
    return interval_report(acc, bootstrap) | {"inputs": inputs}


def score_files(
    gt_json: str | os.PathLike, gt_folder: str | os.PathLike, pred_json: str | os.PathLike,
    pred_folder: str | os.PathLike, unknown: int | str | None = "unknown", workers: int | None = None,
    subset: bool = False, chunk: int = 16, require_unknown: bool = False, anomaly: AnomalyFiles | None = None,
) -> tuple[OpenSetAccumulator, dict]:
    """Score predictions against GT: the accumulator of every image and the ``inputs`` block
    (the files, the unknown category, the GT's protocol).

    Args:
        gt_json, gt_folder: GT in COCO panoptic format.
        pred_json, pred_folder: predictions in the same format (``annotations`` with
            ``image_id``, ``file_name`` and ``segments_info``; dataset category ids).
        unknown: the ``unknown`` category, by name or id; ``None``: a closed-world split. A name
            that no GT category has also means a closed-world split, unless ``require_unknown``.
        workers: processes (default: all cores; 0 or 1: in this process).
        subset: score only the GT images that have a prediction (default: every GT image
            must have one, as in panopticapi).
        chunk: images per task given to a worker.
        require_unknown: an ``unknown`` name or id that no GT category has is an error.
        anomaly: also SegmentMeIfYouCan's metrics (module docstring), on a split with unknowns.

    Raises:
        PanopticFilesError: missing, unreadable or malformed files (naming the file, the image
            and the field), an ``unknown`` id not among the categories, predictions for unknown
            images, a GT image without prediction (unless ``subset``), a GT area that disagrees
            with its PNG, or ids inconsistent with a PNG.
    """
    gt = load_json(gt_json, "GT")
    pred = load_json(pred_json, "prediction")
    gt_anns = read_annotations(gt, gt_json, "GT")
    spec = _spec(gt, gt_json, unknown, require_unknown)
    known_cats = spec.categories
    preds = read_annotations(pred, pred_json, "prediction")
    stray = sorted(set(preds) - set(gt_anns), key=str)
    if stray:
        raise PanopticFilesError(_stray_message(stray, preds, gt, gt_anns, pred_json, gt_json))
    sizes = {img["id"]: (img["height"], img["width"]) for img in gt.get("images", [])
             if isinstance(img, dict) and {"id", "height", "width"} <= set(img)}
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
                                     f"categories of {gt_json} lack; score them against the split's JSON that "
                                     "lists them (an open-world split's lists `unknown`: its prepared JSON, or "
                                     "python tools/make_openworld_split.py), or predict with a model of this "
                                     "dataset's categories")
        where = f"GT JSON {gt_json}, image {image_id} ({ga['file_name']})"
        # The GT side is checked image by image (check_ground_truth, in _score); a repeated
        # predicted id would merge two segments.
        ids = [s["id"] for s in pa["segments_info"]]
        if len(set(ids)) != len(ids):
            dup = sorted({i for i in ids if ids.count(i) > 1})
            raise PanopticFilesError(f"{pred_json}, image {image_id}: segments_info lists prediction segment id(s) "
                                     f"{dup} more than once")
        pairs.append((str(Path(gt_folder) / ga["file_name"]), ga["segments_info"],
                      str(Path(pred_folder) / pa["file_name"]), pa["segments_info"], where,
                      sizes.get(image_id), image_id))
    for gp, _, pp, *_ in pairs[:1]:
        for p in (gp, pp):
            if not Path(p).is_file():
                raise PanopticFilesError(f"panoptic PNG {p} does not exist")
    if anomaly is not None and anomaly.maps is not None and not Path(anomaly.maps).is_dir():
        raise PanopticFilesError(f"the anomaly-map folder {anomaly.maps} does not exist")
    tasks = [(spec, pairs[i:i + chunk], anomaly) for i in range(0, len(pairs), chunk)]
    if workers is None:
        workers = os.cpu_count() or 1
    total = OpenSetAccumulator(spec, None if anomaly is None else AnomalyAccumulator(anomaly.rules))
    if workers <= 1 or len(tasks) <= 1:
        for t in tasks:
            total += _score(t)
    else:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            for acc in pool.map(_score, tasks):
                total += acc
    return total, {"gt_json": str(gt_json), "pred_json": str(pred_json), "unknown_category": spec.unknown,
                   "gt_protocol": (gt.get("info") or {}).get("protocol")}
