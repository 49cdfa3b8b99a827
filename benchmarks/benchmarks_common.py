"""Helpers shared by the benchmark scripts (run as ``python benchmarks/<script>.py``)."""

from __future__ import annotations

from detectron2.data import MetadataCatalog

from hyp2former.data import panoptic_metadata
from hyp2former.data.coco_openworld import coco_categories

__all__ = ["register_coco133"]


def register_coco133() -> str:
    """A metadata-only dataset name with the 133 COCO classes and the COCO H4 hierarchy."""
    name = "bench_coco133_metadata"
    meta = MetadataCatalog.get(name)
    if getattr(meta, "known_classes", None) is None:
        meta.set(**panoptic_metadata(coco_categories()), hierarchy="coco_panoptic_h4.yaml")
    return name
