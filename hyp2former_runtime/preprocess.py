"""Test-time input preparation, as detectron2's ``DefaultPredictor`` does it, in NumPy.

``DefaultPredictor`` resizes with ``ResizeShortestEdge``, whose ``ResizeTransform`` calls
Pillow's ``Image.resize(..., BILINEAR)`` on uint8 images. :func:`resize_bilinear` computes
the same pixels without Pillow: Pillow's separable resampling with a triangle filter widened by
the scale when it shrinks (antialiasing), its coefficients rounded to 22-bit fixed point, the
horizontal pass first, each pass rounded to uint8 (``tests/test_runtime.py`` compares it with
Pillow bit for bit).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Prepared", "prepare", "resize_bilinear", "shortest_edge_size"]

PRECISION_BITS = 32 - 8 - 2  # Pillow's fixed point for 8-bit images


def shortest_edge_size(h: int, w: int, short_edge: int, max_size: int) -> tuple[int, int]:
    """detectron2's ``ResizeShortestEdge.get_output_shape``: ``(new_h, new_w)``."""
    size = short_edge * 1.0
    scale = size / min(h, w)
    newh, neww = (size, scale * w) if h < w else (scale * h, size)
    if max(newh, neww) > max_size:
        scale = max_size * 1.0 / max(newh, neww)
        newh, neww = newh * scale, neww * scale
    return int(newh + 0.5), int(neww + 0.5)


def _coefficients(in_size: int, out_size: int) -> tuple[np.ndarray, np.ndarray]:
    """Source indices ``[out, k]`` and 22-bit integer weights ``[out, k]`` of one axis."""
    scale = in_size / out_size
    filterscale = max(scale, 1.0)
    support = 1.0 * filterscale
    ksize = int(math.ceil(support)) * 2 + 1
    idx = np.zeros((out_size, ksize), dtype=np.int64)
    kk = np.zeros((out_size, ksize), dtype=np.int64)
    for xx in range(out_size):
        center = (xx + 0.5) * scale
        xmin = max(int(center - support + 0.5), 0)
        xmax = min(int(center + support + 0.5), in_size) - xmin
        x = np.arange(xmax)
        t = np.abs((x + xmin - center + 0.5) / filterscale)
        w = np.where(t < 1.0, 1.0 - t, 0.0)
        total = w.sum()
        if total != 0.0:
            w = w / total
        fixed = np.where(w < 0, np.trunc(-0.5 + w * (1 << PRECISION_BITS)), np.trunc(0.5 + w * (1 << PRECISION_BITS)))
        idx[xx, :xmax] = xmin + x
        kk[xx, :xmax] = fixed.astype(np.int64)
    return idx, kk


def _pass(img: np.ndarray, axis: int, out_size: int) -> np.ndarray:
    idx, kk = _coefficients(img.shape[axis], out_size)
    src = np.take(img.astype(np.int64), idx, axis=axis)  # [..., out, k, ...]
    shape = [1] * src.ndim
    shape[axis], shape[axis + 1] = kk.shape
    acc = (src * kk.reshape(shape)).sum(axis=axis + 1) + (1 << (PRECISION_BITS - 1))
    return np.clip(acc >> PRECISION_BITS, 0, 255).astype(np.uint8)


def resize_bilinear(image: np.ndarray, new_h: int, new_w: int) -> np.ndarray:
    """Pillow's ``resize((new_w, new_h), BILINEAR)`` of an ``[H, W]`` or ``[H, W, C]`` uint8 image."""
    if image.dtype != np.uint8:
        raise ValueError(f"resize_bilinear takes uint8 images, got {image.dtype}")
    out = image
    if new_w != image.shape[1]:
        out = _pass(out, 1, new_w)
    if new_h != image.shape[0]:
        out = _pass(out, 0, new_h)
    return out if out is not image else image.copy()


@dataclass
class Prepared:
    """A network input.

    Attributes:
        image: ``[1, 3, H_pad, W_pad]`` float32, normalised and zero-padded.
        image_hw: the resized image's size inside the padding.
        out_hw: the original image's size (the size of the result).
    """

    image: np.ndarray
    image_hw: tuple[int, int]
    out_hw: tuple[int, int]


def prepare(image_bgr: np.ndarray, spec_input: dict) -> Prepared:
    """``DefaultPredictor``'s preparation of a BGR ``[H, W, 3]`` uint8 image (``cv2.imread``'s
    order), then the model's normalisation and padding.

    ``spec_input``: the ``input`` block of ``runtime.json`` (format, mean, std, test sizes,
    size divisibility).
    """
    if image_bgr.ndim != 3 or image_bgr.shape[2] != 3 or image_bgr.dtype != np.uint8:
        raise ValueError(f"expected an [H, W, 3] uint8 BGR image, got shape {image_bgr.shape} {image_bgr.dtype}")
    h, w = image_bgr.shape[:2]
    img = image_bgr[:, :, ::-1] if spec_input["format"] == "RGB" else image_bgr
    short = int(spec_input["min_size_test"])
    if short > 0:
        nh, nw = shortest_edge_size(h, w, short, int(spec_input["max_size_test"]))
        img = resize_bilinear(np.ascontiguousarray(img), nh, nw)
    x = img.astype(np.float32).transpose(2, 0, 1)
    mean = np.asarray(spec_input["pixel_mean"], dtype=np.float32)[:, None, None]
    std = np.asarray(spec_input["pixel_std"], dtype=np.float32)[:, None, None]
    x = (x - mean) / std
    div = int(spec_input["size_divisibility"])
    ih, iw = x.shape[1:]
    ph, pw = (-(-ih // div) * div, -(-iw // div) * div) if div > 1 else (ih, iw)
    padded = np.zeros((1, 3, ph, pw), dtype=np.float32)
    padded[0, :, :ih, :iw] = x
    return Prepared(padded, (int(ih), int(iw)), (int(h), int(w)))
