"""The zoo's regression gate: each zoo model on a fixed subset of ``shapes_ow``, scored by the
standalone evaluator (``python -m hyp2former.evaluate``) and compared with the report stored
beside its weights (``regression.json``).

The subset is the first :data:`SUBSET_IMAGES` images of ``val_closed`` (closed mode) and of
``val_open`` (the model's open-world mode: ``hierarchy`` with a hyperbolic branch, else
``all_remaining``). The generator draws every image from its own seed, so these images are
rendered alone, in a second, byte-identical to the full split's first images.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

from .zoo import _folder, get_config, load_checkpoint

__all__ = ["SUBSET_IMAGES", "TOLERANCE", "regression_reports", "stored_reports"]

SUBSET_IMAGES = 32
TOLERANCE = 1.0  # PQ points a report may drop below the stored one
FILE = "regression.json"


def _subset_dataset(root: Path) -> dict[str, str]:
    """Render the subset under ``root`` and register it; returns split -> dataset name."""
    from ..data.shapes_ow import register as reg
    from ..data.shapes_ow.generator import ShapesOWSpec

    spec = replace(ShapesOWSpec(), num_images=(("val_closed", SUBSET_IMAGES), ("val_open", SUBSET_IMAGES)))
    prefix = f"shapes_ow_regression{SUBSET_IMAGES}"
    from detectron2.data import DatasetCatalog

    names = [f"{prefix}_{s}" for s, _ in spec.num_images]
    if names[0] not in DatasetCatalog.list():
        names = reg.register_shapes_ow(prefix, root=root / prefix, spec=spec)
    return {n[len(prefix) + 1:]: n for n in names}


def _modes(cfg) -> dict[str, str]:
    return {"val_closed": "closed",
            "val_open": "hierarchy" if cfg.MODEL.HYP2FORMER.HYPERBOLIC_ON else "all_remaining"}


def regression_reports(name: str, work: str | Path) -> dict[str, dict]:
    """``{"<split>/<mode>": report}`` of zoo model ``name`` on the subset (files under ``work``)."""
    from detectron2.data import DatasetCatalog, MetadataCatalog
    from detectron2.modeling import build_model

    from ..evaluation.export import write_predictions
    from ..evaluation.panoptic_files import evaluate_files

    work = Path(work)
    datasets = _subset_dataset(work)
    out = {}
    base = get_config(name)
    for split, mode in _modes(base).items():
        ds = datasets[split]
        DatasetCatalog.get(ds)  # renders the subset on first use
        cfg = base.clone()
        cfg.defrost()
        cfg.MODEL.DEVICE = "cpu"
        cfg.MODEL.HYP2FORMER.MINING.MODE = mode
        cfg.DATASETS.TEST = (ds,)
        cfg.freeze()
        model = build_model(cfg)
        load_checkpoint(model, cfg.MODEL.WEIGHTS)
        pred_dir = work / f"{name.replace('/', '__')}__{split}"
        pred_json, pred_png = write_predictions(model, cfg, ds, pred_dir)
        meta = MetadataCatalog.get(ds)
        out[f"{split}/{mode}"] = evaluate_files(meta.panoptic_json, meta.panoptic_root, pred_json, pred_png,
                                                unknown="unknown" if split == "val_open" else None, workers=0)
        out[f"{split}/{mode}"]["inputs"] = {"gt_json": meta.panoptic_json, "gt_folder": meta.panoptic_root,
                                            "pred_json": str(pred_json), "pred_folder": str(pred_png)}
    return out


def stored_reports(name: str) -> dict:
    """The stored ``regression.json`` of zoo model ``name`` (``{}`` when it has none)."""
    path = _folder(name) / FILE
    return json.loads(path.read_text()) if path.is_file() else {}


def write_stored_reports(name: str, work: str | Path) -> Path:
    """Compute and store the regression reports of ``name`` (run when a model is packaged)."""
    reports = regression_reports(name, work)
    payload = {"subset_images": SUBSET_IMAGES, "tolerance": TOLERANCE,
               "reports": {k: {"percent": v["percent"], "images": v["images"]} for k, v in reports.items()}}
    path = _folder(name) / FILE
    path.write_text(json.dumps(payload, indent=2, sort_keys=True))
    return path
