"""Shape geometry of ``shapes_ow``: the unit polygons of every thing class, their rasterisation,
and the best-aligned IoU by which the held-out classes were chosen (``best_aligned_iou``)."""

from __future__ import annotations

import math
from collections.abc import Callable

import cv2
import numpy as np

__all__ = ["BAR", "best_aligned_iou", "draw_shape", "shape_polygons"]

BAR = 0.28  # half-width of a block bar, in unit shape coordinates


# ----------------------------------------------------------------- shapes (unit polygons)
def _regular(n: int, phase: float = 0.0, r: float = 1.0) -> np.ndarray:
    t = phase + np.arange(n) * 2 * math.pi / n
    return np.stack([r * np.cos(t), r * np.sin(t)], -1)


def _star(points: int, inner: float) -> np.ndarray:
    t = -math.pi / 2 + np.arange(2 * points) * math.pi / points
    r = np.where(np.arange(2 * points) % 2 == 0, 1.0, inner)
    return np.stack([r * np.cos(t), r * np.sin(t)], -1)


def _arc(a0: float, a1: float, r: float = 1.0, n: int = 48, sx: float = 1.0, sy: float = 1.0) -> np.ndarray:
    t = np.linspace(a0, a1, n)
    return np.stack([r * sx * np.cos(t), r * sy * np.sin(t)], -1)


def _bars(rects: list[tuple[float, float, float, float]]) -> list[np.ndarray]:
    return [np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], float) for x0, y0, x1, y1 in rects]


def _wave() -> np.ndarray:
    x = np.linspace(-1, 1, 40)
    y = 0.45 * np.sin(x * math.pi * 1.5)
    return np.concatenate([np.stack([x, y + 0.22], -1), np.stack([x[::-1], y[::-1] - 0.22], -1)])


_W = BAR
_DIAMOND = np.array([[1.0, 0.0], [0.0, 0.6], [-1.0, 0.0], [0.0, -0.6]])
_SHAPES: dict[str, Callable[[], tuple[list[np.ndarray], list[np.ndarray]]]] = {
    # polygon: convex, straight edges
    "triangle": lambda: ([_regular(3, -math.pi / 2)], []),
    "square": lambda: ([_regular(4, math.pi / 4)], []),
    "rhombus": lambda: ([np.array([[1.0, 0.0], [0.0, 0.5], [-1.0, 0.0], [0.0, -0.5]])], []),
    "rectangle": lambda: ([np.array([[1.0, 0.4], [-1.0, 0.4], [-1.0, -0.4], [1.0, -0.4]])], []),
    "trapezoid": lambda: ([np.array([[1.0, -0.5], [0.4, 0.5], [-0.4, 0.5], [-1.0, -0.5]])], []),
    # round: circular / elliptic arcs, at most one straight cut
    "circle": lambda: ([_arc(0, 2 * math.pi, n=64)], []),
    "ellipse": lambda: ([_arc(0, 2 * math.pi, n=64, sy=0.5)], []),
    "half_disc": lambda: ([_arc(0, math.pi, n=48)], []),
    "quarter_disc": lambda: ([np.concatenate([[[0.0, 0.0]], _arc(0, math.pi / 2, n=32)])], []),
    "crescent": lambda: ([np.concatenate([_arc(-math.pi / 2, math.pi / 2, n=48),
                                          _arc(math.pi / 2, -math.pi / 2, n=48, sx=0.45)])], []),
    # block: axis-aligned bars of half-width BAR
    "plus": lambda: (_bars([(-1, -_W, 1, _W), (-_W, -1, _W, 1)]), []),
    "tee": lambda: (_bars([(-1, -1, 1, -1 + 2 * _W), (-_W, -1, _W, 1)]), []),
    "ell": lambda: (_bars([(-0.8, -1, -0.8 + 2 * _W, 1), (-0.8, 1 - 2 * _W, 0.9, 1)]), []),
    "letter_h": lambda: (_bars([(-0.9, -1, -0.9 + 2 * _W, 1), (0.9 - 2 * _W, -1, 0.9, 1), (-0.9, -_W, 0.9, _W)]), []),
    "zigzag": lambda: (_bars([(-1, -1, _W, -1 + 2 * _W), (-_W, -1, _W, 1), (-_W, 1 - 2 * _W, 1, 1)]), []),
    # star: radial spikes
    "star3": lambda: ([_star(3, 0.3)], []),
    "star4": lambda: ([_star(4, 0.35)], []),
    "star5": lambda: ([_star(5, 0.42)], []),
    "star6": lambda: ([_star(6, 0.5)], []),
    "star8": lambda: ([_star(8, 0.6)], []),
    # frame: hollow outline of a convex shape
    "ring": lambda: ([_arc(0, 2 * math.pi, n=64)], [_arc(0, 2 * math.pi, 0.6, 48)]),
    "square_frame": lambda: ([_regular(4, math.pi / 4)], [_regular(4, math.pi / 4, 0.6)]),
    "diamond_frame": lambda: ([_DIAMOND], [_DIAMOND * 0.55]),
    "oval_frame": lambda: ([_arc(0, 2 * math.pi, n=64, sy=0.55)], [_arc(0, 2 * math.pi, 0.6, 48, sy=0.45)]),
    "triangle_frame": lambda: ([_regular(3, -math.pi / 2)], [_regular(3, -math.pi / 2, 0.5)]),
    # out of taxonomy: no family's trait
    "wave": lambda: ([_wave()], []),
    "bolt": lambda: ([np.array([[-0.3, -1], [0.5, -1], [0.1, -0.15], [0.6, -0.15], [-0.4, 1],
                                [-0.05, 0.1], [-0.55, 0.1]])], []),
}


def shape_polygons(kind: str) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Unit-size outline of a shape: (filled polygons, hole polygons) in ``[-1, 1]²``."""
    if kind not in _SHAPES:
        raise KeyError(f"unknown shape kind {kind!r}; known: {sorted(_SHAPES)}")
    return _SHAPES[kind]()


def draw_shape(size: int, kind: str, cx: float, cy: float, r: float, angle: float) -> np.ndarray:
    """Mask ``[size, size]`` bool of shape ``kind`` with radius ``r`` px at ``(cx, cy)``.

    Each polygon is filled on its own (``cv2.fillPoly`` with several polygons would XOR
    their overlaps), then the holes are cleared.
    """
    polys, holes = shape_polygons(kind)
    rot = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
    mask = np.zeros((size, size), np.uint8)
    shift = 4  # sub-pixel precision of cv2.fillPoly

    def to_px(p: np.ndarray) -> np.ndarray:
        q = (p @ rot.T) * r + np.array([cx, cy])
        return np.round(q * (1 << shift)).astype(np.int32)

    for p in polys:
        cv2.fillPoly(mask, [to_px(p)], 1, lineType=cv2.LINE_8, shift=shift)
    for p in holes:
        cv2.fillPoly(mask, [to_px(p)], 0, lineType=cv2.LINE_8, shift=shift)
    return mask.astype(bool)


def _canonical(kind: str, size: int, area: float, angle: float) -> np.ndarray:
    """``kind`` rotated by ``angle`` with ``area`` pixels, its centroid at the canvas centre."""
    probe = draw_shape(size, kind, size / 2, size / 2, size / 4, angle)
    r = size / 4 * math.sqrt(area / max(int(probe.sum()), 1))
    m = draw_shape(size, kind, size / 2, size / 2, r, angle)
    ys, xs = np.nonzero(m)
    shift = np.float32([[1, 0, size / 2 - xs.mean()], [0, 1, size / 2 - ys.mean()]])
    return cv2.warpAffine(m.astype(np.uint8), shift, (size, size), flags=cv2.INTER_NEAREST).astype(bool)


def best_aligned_iou(a: str, b: str, size: int = 128, rotations: int = 72,
                     scales: tuple[float, ...] = (0.8, 0.9, 1.0, 1.1, 1.25)) -> float:
    """Best mask IoU of shape ``b`` against shape ``a`` over rotation and scale.

    Both are rasterised on a ``size`` canvas with their centroids at the centre; ``a`` with
    ``size² / 6.5`` pixels, ``b`` with that area times each of ``scales`` and rotated by each
    of ``rotations`` equal steps. Shapes are never mirrored (the generator only rotates them).
    """
    area = size * size / 6.5
    ref = _canonical(a, size, area, 0.0)
    best = 0.0
    for k in range(rotations):
        for s in scales:
            m = _canonical(b, size, area * s, 2 * math.pi * k / rotations)
            best = max(best, float((ref & m).sum() / (ref | m).sum()))
    return best
