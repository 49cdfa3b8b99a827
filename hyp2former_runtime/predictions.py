"""Prediction files in the COCO panoptic format (``panoptic/<stem>.png`` + ``predictions.json``
with dataset category ids), the input of ``python -m hyp2former_eval``. The eager model
(:func:`hyp2former.evaluation.export.write_predictions`), the runtime's command line and the
export check all write them with :class:`PredictionWriter`."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .panoptic_codec import id2rgb

__all__ = ["PredictionWriter"]


class PredictionWriter:
    """Collects one image's panoptic result at a time.

    Args:
        out_dir: gets ``panoptic/`` and, from :meth:`write`, ``predictions.json``.
        to_dataset: contiguous category id -> dataset id (``unknown`` included).
    """

    def __init__(self, out_dir: str | Path, to_dataset: dict[int, int]) -> None:
        self.out_dir = Path(out_dir)
        self.png_dir = self.out_dir / "panoptic"
        self.png_dir.mkdir(parents=True, exist_ok=True)
        self.to_dataset = to_dataset
        self.annotations: list[dict] = []

    def add(self, image_id, file_name: str, panoptic: np.ndarray, segments: list[dict]) -> None:
        """Write ``panoptic`` ``[H, W]`` (segment ids) as ``panoptic/<stem of file_name>.png`` and
        record its ``segments`` (``id``, contiguous ``category_id``, ``score``)."""
        import cv2

        stem = Path(file_name).stem
        cv2.imwrite(str(self.png_dir / f"{stem}.png"), id2rgb(panoptic)[..., ::-1])  # BGR for cv2
        self.annotations.append({"image_id": image_id, "file_name": f"{stem}.png", "segments_info": [
            {"id": s["id"], "category_id": self.to_dataset[s["category_id"]], "score": round(float(s["score"]), 4),
             **({"unknown": True} if s.get("unknown") else {})}
            for s in segments]})

    def write(self) -> Path:
        """``predictions.json``; returns its path."""
        path = self.out_dir / "predictions.json"
        path.write_text(json.dumps({"annotations": self.annotations}, sort_keys=True))
        return path
