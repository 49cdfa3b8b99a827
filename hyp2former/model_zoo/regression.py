"""The zoo's regression gate: each zoo model on a fixed subset of ``shapes_ow``, scored by the
standalone evaluator (``python -m hyp2former_eval``) and compared with the report stored
beside its weights (``regression.json``).

The subset is the registered ``shapes_ow_first32_val_closed`` / ``shapes_ow_first32_val_open``
(the first :data:`SUBSET_IMAGES` images of each split, byte-identical to the full splits').
Every pass uses the zoo config as shipped (its object threshold and mining settings, chosen on
``val_open_tune``); ``val_closed`` is also scored in closed mode (mining off), so the closed-world
model is guarded as well.
"""

from __future__ import annotations

import json
from pathlib import Path

from .. import jsonio
from ..data.datasets.shapes_ow.register import FIRST_IMAGES
from .paths import folder as _folder
from .zoo import get_config, load_checkpoint

__all__ = ["SUBSET_IMAGES", "TOLERANCE", "passes", "regression_reports", "stored_reports"]

SUBSET_IMAGES = FIRST_IMAGES
TOLERANCE = 1.0  # PQ points a report may drop below the stored one
FILE = "regression.json"


RESULTS_FILE = "results.json"


def subset_dataset(split: str, full: bool = False) -> str:
    """The registered subset of ``split`` (``val_closed`` or ``val_open``), or the whole split."""
    return f"shapes_ow_{split}" if full else f"shapes_ow_first{SUBSET_IMAGES}_{split}"


def passes(cfg) -> list[tuple[str, str]]:
    """``(split, mining mode)`` of every regression pass of a zoo config."""
    mode = cfg.MODEL.HYP2FORMER.MINING.MODE
    out = [("val_closed", "closed"), ("val_closed", mode), ("val_open", mode)]
    return list(dict.fromkeys(out))


def regression_reports(name: str, work: str | Path, full: bool = False) -> dict[str, dict]:
    """``{"<split>/<mode>": report}`` of zoo model ``name`` on the subset, or on the whole splits
    if ``full`` (files under ``work``)."""
    from detectron2.data import MetadataCatalog
    from detectron2.modeling import build_model

    from hyp2former_eval.score import evaluate_files

    from ..evaluation.export import write_predictions

    work = Path(work)
    out = {}
    base = get_config(name)
    for split, mode in passes(base):
        ds = subset_dataset(split, full)
        cfg = base.clone()
        cfg.defrost()
        cfg.MODEL.DEVICE = "cpu"
        cfg.MODEL.HYP2FORMER.MINING.MODE = mode
        cfg.DATASETS.TEST = (ds,)
        cfg.freeze()
        model = build_model(cfg)
        load_checkpoint(model, cfg.MODEL.WEIGHTS)
        pred_dir = work / f"{name.replace('/', '__')}__{split}__{mode}"
        pred_json, pred_png = write_predictions(model, cfg, ds, pred_dir)
        meta = MetadataCatalog.get(ds)
        gt_json = meta.panoptic_json if split == "val_open" or mode == "closed" else \
            open_world_gt(meta, pred_dir / "gt_with_unknown.json")
        out[f"{split}/{mode}"] = evaluate_files(gt_json, meta.panoptic_root, pred_json, pred_png,
                                                unknown=None if mode == "closed" else "unknown", workers=0)
        out[f"{split}/{mode}"]["inputs"] = {"gt_json": str(gt_json), "gt_folder": meta.panoptic_root,
                                            "pred_json": str(pred_json), "pred_folder": str(pred_png)}
    return out


def open_world_gt(meta, path: Path) -> Path:
    """A closed split's GT JSON with the ``unknown`` category declared (no segment has it), so
    that an open-set model's predictions on it can be scored: every ``unknown`` it predicts there
    is a false unknown."""
    gt = json.loads(Path(meta.panoptic_json).read_text())
    if not any(c["name"] == "unknown" for c in gt["categories"]):
        gt["categories"].append({"id": meta.unknown_dataset_id, "name": "unknown", "isthing": 1,
                                 "color": list(meta.unknown_color)})
    path.write_text(json.dumps(gt))
    return path


def stored_reports(name: str) -> dict:
    """The stored ``regression.json`` of zoo model ``name`` (``{}`` when it has none)."""
    path = _folder(name) / FILE
    return json.loads(path.read_text()) if path.is_file() else {}


def write_stored_reports(name: str, work: str | Path, full: bool = False) -> Path:
    """Compute and store the regression reports of ``name`` (run when a model is packaged):
    ``regression.json`` on the subset, or with ``full`` the zoo's results on the whole splits,
    ``results.json`` (the README's zoo table; ``tests/test_docs_numbers.py`` checks it)."""
    reports = regression_reports(name, work, full)
    payload = {"subset_images": None if full else SUBSET_IMAGES, "tolerance": TOLERANCE,
               "reports": {k: {"percent": v["percent"], "images": v["images"]} for k, v in reports.items()}}
    path = _folder(name) / (RESULTS_FILE if full else FILE)
    path.write_text(jsonio.dumps(payload, indent=2, sort_keys=True))
    return path
