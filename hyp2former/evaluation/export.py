"""Write a model's panoptic predictions as COCO panoptic files (PNG + JSON, dataset ids), the
input of ``python -m hyp2former.evaluate``."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import torch
from detectron2.data import DatasetCatalog, MetadataCatalog, build_detection_test_loader

from ..data import build_mapper
from ..data.panoptic_codec import id2rgb

__all__ = ["contiguous_to_dataset", "write_predictions"]


def contiguous_to_dataset(meta) -> dict[int, int]:
    """Contiguous category id -> dataset id (``unknown`` included) of a dataset's metadata."""
    out = {v: k for k, v in meta.thing_dataset_id_to_contiguous_id.items()}
    out.update({v: k for k, v in meta.stuff_dataset_id_to_contiguous_id.items()})
    unknown_contig, unknown_id = getattr(meta, "unknown_contiguous_id", None), getattr(meta, "unknown_dataset_id", None)
    if unknown_contig is not None and unknown_id is not None:
        out[unknown_contig] = unknown_id
    return out


def write_predictions(model: torch.nn.Module, cfg, dataset: str, out_dir: str | Path,
                      limit: int | None = None) -> tuple[Path, Path]:
    """Run ``model`` (eval mode) over ``dataset`` (its first ``limit`` images) and write
    ``out_dir/panoptic/<stem>.png`` and ``out_dir/predictions.json``. Returns both paths."""
    out_dir = Path(out_dir)
    png_dir = out_dir / "panoptic"
    png_dir.mkdir(parents=True, exist_ok=True)
    meta = MetadataCatalog.get(dataset)
    to_dataset = contiguous_to_dataset(meta)
    records = DatasetCatalog.get(dataset)
    if limit is not None:
        records = records[:limit]
    loader = build_detection_test_loader(records, mapper=build_mapper(cfg, False), num_workers=0)
    annotations = []
    model.eval()
    with torch.inference_mode():
        for batch in loader:
            for inp, out in zip(batch, model(batch)):
                pan, infos = out["panoptic_seg"]
                stem = Path(inp["file_name"]).stem
                cv2.imwrite(str(png_dir / f"{stem}.png"), id2rgb(pan.cpu().numpy())[..., ::-1])  # BGR for cv2
                annotations.append({"image_id": inp["image_id"], "file_name": f"{stem}.png", "segments_info": [
                    {"id": s["id"], "category_id": to_dataset[s["category_id"]], "score": round(float(s["score"]), 4)}
                    for s in infos]})
    json_path = out_dir / "predictions.json"
    json_path.write_text(json.dumps({"annotations": annotations}, sort_keys=True))
    return json_path, png_dir
