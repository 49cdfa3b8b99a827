"""Single-image prediction and drawing, shared by ``tools/demo.py`` and the main job."""

from __future__ import annotations

import cv2
import numpy as np
import torch
from detectron2.data import MetadataCatalog
from detectron2.data import transforms as T
from detectron2.modeling import build_model
from detectron2.utils.visualizer import ColorMode, Visualizer

from .model_zoo import load_checkpoint

__all__ = ["Predictor", "class_name", "draw_anomaly", "draw_panoptic"]


class Predictor:
    """Build a model from ``cfg``, load ``cfg.MODEL.WEIGHTS`` (``zoo://`` names too) and run it on
    ``[H, W, 3]`` uint8 images in ``cfg.INPUT.FORMAT``, resized as at test time.

    Calling it returns the model's output dict for the image (at the image's own size).
    """

    def __init__(self, cfg) -> None:
        self.cfg = cfg.clone()
        self.model = build_model(self.cfg).eval()
        load_checkpoint(self.model, cfg.MODEL.WEIGHTS)
        self.aug = T.ResizeShortestEdge(cfg.INPUT.MIN_SIZE_TEST, cfg.INPUT.MAX_SIZE_TEST)
        self.input_format = cfg.INPUT.FORMAT
        name = cfg.DATASETS.TEST[0] if cfg.DATASETS.TEST else cfg.DATASETS.TRAIN[0]
        self.metadata = MetadataCatalog.get(name)

    @torch.no_grad()
    def __call__(self, image: np.ndarray) -> dict:
        if image.ndim != 3 or image.shape[2] != 3:
            raise ValueError(f"expected an [H, W, 3] image, got shape {image.shape}")
        h, w = image.shape[:2]
        resized = self.aug.get_transform(image).apply_image(image)
        tensor = torch.as_tensor(np.ascontiguousarray(resized.transpose(2, 0, 1)))
        return self.model([{"image": tensor, "height": h, "width": w}])[0]


def class_name(metadata, category_id: int) -> str:
    """The name of a predicted contiguous ``category_id``: ``unknown`` for the metadata's
    ``unknown_contiguous_id``, else its entry of ``stuff_classes`` (detectron2's list of every class
    by contiguous id)."""
    if category_id == getattr(metadata, "unknown_contiguous_id", None):
        return "unknown"
    names = list(getattr(metadata, "stuff_classes", []) or [])
    if not 0 <= category_id < len(names):
        raise KeyError(f"contiguous category {category_id} has no name in the metadata's stuff_classes "
                       f"({len(names)} names)")
    return names[category_id]


def draw_panoptic(rgb: np.ndarray, panoptic: torch.Tensor, segments: list[dict], metadata,
                  unknown_id: int | None, scale: float = 1.0) -> np.ndarray:
    """Overlay: known segments in their class colours (detectron2 ``Visualizer``), ``unknown``
    segments in red with red outlines and an ``unknown`` label. Returns ``[H', W', 3]`` RGB."""
    known = [{k: v for k, v in s.items() if k != "query"} for s in segments if s["category_id"] != unknown_id]
    unknown = [s for s in segments if s["category_id"] == unknown_id]
    pan = panoptic.cpu().clone()
    for s in unknown:  # the panoptic drawing skips them; they are drawn after, on top
        pan[pan == s["id"]] = 0
    vis = Visualizer(rgb, metadata, scale=scale, instance_mode=ColorMode.IMAGE)
    if known:
        vis.draw_panoptic_seg(pan, known)
    for s in unknown:
        mask = (panoptic == s["id"]).cpu().numpy()
        vis.draw_binary_mask(mask, color=(1.0, 0.0, 0.0), edge_color=(1.0, 0.0, 0.0), text="unknown", alpha=0.45)
    return vis.output.get_image()


def draw_anomaly(rgb: np.ndarray, anomaly_map: np.ndarray, size: tuple[int, int] | None = None) -> np.ndarray:
    """The anomaly map ``[H, W]`` in ``[0, 1]`` as a heat map (OpenCV's ``inferno``: black 0, yellow
    1) blended over the image (60 % heat where the score is above 0), resized to ``size``
    (``(h, w)``, default the image's). Returns ``[h, w, 3]`` RGB uint8."""
    heat = cv2.applyColorMap(np.round(np.clip(anomaly_map, 0, 1) * 255).astype(np.uint8), cv2.COLORMAP_INFERNO)
    heat = heat[..., ::-1].astype(np.float32)
    alpha = np.where(anomaly_map > 0, 0.6, 0.25)[..., None]
    out = (alpha * heat + (1 - alpha) * rgb.astype(np.float32)).round().astype(np.uint8)
    if size is not None and tuple(out.shape[:2]) != tuple(size):
        out = cv2.resize(out, (size[1], size[0]), interpolation=cv2.INTER_NEAREST)
    return out
