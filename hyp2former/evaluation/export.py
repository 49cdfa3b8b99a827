"""Write a model's panoptic predictions as COCO panoptic files (PNG + JSON, dataset ids), the
input of ``python -m hyp2former_eval``."""

from __future__ import annotations

from pathlib import Path

import torch
from detectron2.data import DatasetCatalog, MetadataCatalog, build_detection_test_loader

from hyp2former_runtime.predictions import PredictionWriter

from ..data import build_mapper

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
    meta = MetadataCatalog.get(dataset)
    writer = PredictionWriter(out_dir, contiguous_to_dataset(meta))
    records = DatasetCatalog.get(dataset)
    if limit is not None:
        records = records[:limit]
    loader = build_detection_test_loader(records, mapper=build_mapper(cfg, False), num_workers=0)
    model.eval()
    with torch.inference_mode():
        for batch in loader:
            for inp, out in zip(batch, model(batch)):
                pan, infos = out["panoptic_seg"]
                writer.add(inp["image_id"], inp["file_name"], pan.cpu().numpy(), infos)
    return writer.write(), writer.png_dir
