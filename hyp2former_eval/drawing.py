"""Panoptic overlays with OpenCV alone: the runtime's drawing (``python -m hyp2former_runtime
--draw``) and the results page's where detectron2 is not installed (:mod:`.page.draw`).

Colours are BGR ``uint8`` triples; masks ``[H, W]`` bool; images ``[H, W, 3]`` BGR ``uint8``.
"""

from __future__ import annotations

import zlib
from collections.abc import Mapping, Sequence

import cv2
import numpy as np

__all__ = ["UNKNOWN_BGR", "category_color", "draw_segments", "label", "outline"]

UNKNOWN_BGR = (0, 0, 255)  # red: unknown segments, on every picture Hyp2Former draws
_WHITE, _BLACK = (255, 255, 255), (0, 0, 0)


def category_color(category_id: int) -> tuple[int, int, int]:
    """A stable RGB colour for a category without one (a hash of its id, never pure red)."""
    h = zlib.crc32(str(int(category_id)).encode())
    rgb = [64 + (h >> s) % 160 for s in (0, 8, 16)]
    if rgb[0] > 180 and rgb[1] < 90 and rgb[2] < 90:  # too close to the unknown red
        rgb[1] = 150
    return rgb[0], rgb[1], rgb[2]


def _font_scale(shape: tuple[int, ...]) -> float:
    return max(0.3, min(shape[:2]) / 600)


def label(image: np.ndarray, text: str, mask: np.ndarray, color: tuple[int, int, int] = _WHITE) -> None:
    """``text`` at the centre of ``mask`` (clipped to the image), black-edged, in place."""
    ys, xs = np.nonzero(mask)
    if not len(ys):
        return
    scale = _font_scale(image.shape)
    (tw, th), _ = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)
    org = (int(np.clip(xs.mean() - tw / 2, 0, max(0, image.shape[1] - tw))),
           int(np.clip(ys.mean() + th / 2, th, image.shape[0] - 1)))
    cv2.putText(image, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, _BLACK, 3, cv2.LINE_AA)
    cv2.putText(image, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, color, 1, cv2.LINE_AA)


def outline(image: np.ndarray, mask: np.ndarray, color: tuple[int, int, int], thickness: int = 1) -> None:
    """The outer contours of ``mask`` drawn on ``image`` in place."""
    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    cv2.drawContours(image, contours, -1, color, thickness)


def draw_segments(image_bgr: np.ndarray, panoptic: np.ndarray, segments: Sequence[Mapping],
                  colors: Mapping[int, tuple[int, int, int]]) -> np.ndarray:
    """The image with each segment blended in its class colour (``colors``: category id -> RGB)
    and labelled with its ``name`` (else its category id); unknowns outlined and labelled in red.

    Args:
        image_bgr: ``[H, W, 3]`` uint8.
        panoptic: ``[H, W]`` segment ids (0 = void).
        segments: ``id``, ``category_id``, optional ``unknown`` (bool) and ``name``.

    Returns:
        ``[H, W, 3]`` BGR uint8.
    """
    overlay = image_bgr.copy()
    masks = [(s, panoptic == s["id"]) for s in segments]
    for s, mask in masks:
        rgb = colors.get(s["category_id"], (128, 128, 128))
        overlay[mask] = np.asarray(rgb[::-1], dtype=np.uint8)
    out = cv2.addWeighted(image_bgr, 0.5, overlay, 0.5, 0.0)
    for s, mask in masks:
        if s.get("unknown"):
            outline(out, mask, UNKNOWN_BGR)
    for s, mask in masks:
        text = str(s.get("name", s["category_id"]))
        if text:
            label(out, text, mask, UNKNOWN_BGR if s.get("unknown") else _WHITE)
    return out
