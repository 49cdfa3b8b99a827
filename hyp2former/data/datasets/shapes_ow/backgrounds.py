"""Backgrounds of ``shapes_ow`` scenes: textured stuff regions with noise-warped Voronoi borders,
and the amorphous clutter classes (blobs, scribbles, fragments, specks)."""

from __future__ import annotations

import math

import cv2
import numpy as np

__all__ = ["clutter_mask", "stuff_texture", "warped_voronoi"]


# ----------------------------------------------------------------- stuff and clutter
def _smooth_noise(size: int, cells: int, rng: np.random.Generator) -> np.ndarray:
    """Smooth noise ``[size, size]`` in [0, 1] (bicubic upsampling of a ``cells²`` grid)."""
    small = rng.random((cells, cells)).astype(np.float32)
    return cv2.resize(small, (size, size), interpolation=cv2.INTER_CUBIC).clip(0, 1)


def _two_colours(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    c0 = rng.integers(0, 256, 3).astype(np.float32)
    c1 = rng.integers(0, 256, 3).astype(np.float32)
    return c0, c1


def stuff_texture(kind: str, size: int, rng: np.random.Generator) -> np.ndarray:
    """RGB float ``[size, size, 3]`` of a stuff texture; every parameter drawn per call."""
    c0, c1 = _two_colours(rng)
    yy, xx = np.mgrid[0:size, 0:size].astype(np.float32)
    if kind == "stripes":
        th = rng.uniform(0, math.pi)
        period = rng.uniform(5, 14)
        duty = rng.uniform(-0.5, 0.5)
        t = (np.sin((xx * math.cos(th) + yy * math.sin(th)) * 2 * math.pi / period) > duty).astype(np.float32)
    elif kind == "checker":
        cell = rng.uniform(4, 11)
        th = rng.uniform(0, math.pi / 2)
        u, v = xx * math.cos(th) + yy * math.sin(th), -xx * math.sin(th) + yy * math.cos(th)
        t = ((np.floor(u / cell) + np.floor(v / cell)) % 2).astype(np.float32)
    elif kind == "clouds":  # smooth, low-frequency
        t = _smooth_noise(size, int(rng.integers(3, 7)), rng)
    elif kind == "grain":  # high-frequency speckle, slightly anisotropic
        stretch = int(rng.integers(1, 3))
        fine = rng.random((size // 2, size // (2 * stretch))).astype(np.float32)
        t = cv2.resize(fine, (size, size), interpolation=cv2.INTER_NEAREST)
        t = cv2.GaussianBlur(t, (0, 0), rng.uniform(0.4, 1.0))
        t = ((t - t.min()) / max(float(np.ptp(t)), 1e-6))
    else:
        raise KeyError(f"unknown texture {kind!r}")
    return c0 * (1 - t[..., None]) + c1 * t[..., None]


def warped_voronoi(size: int, n: int, rng: np.random.Generator, warp: bool = True) -> np.ndarray:
    """Region labels ``[size, size]`` in ``0..n-1``: Voronoi cells with noise-warped borders
    (``warp=False``: the same cells, straight borders; for tests)."""
    yy, xx = np.mgrid[0:size, 0:size].astype(np.float32)
    amp = rng.uniform(4, 12) * warp
    wx = (_smooth_noise(size, 5, rng) - 0.5) * 2 * amp
    wy = (_smooth_noise(size, 5, rng) - 0.5) * 2 * amp
    seeds = rng.uniform(0, size, (n, 2)).astype(np.float32)
    d = (xx[None] + wx - seeds[:, 0, None, None]) ** 2 + (yy[None] + wy - seeds[:, 1, None, None]) ** 2
    return d.argmin(0)


def _blob_mask(size: int, cx: float, cy: float, r: float, rng: np.random.Generator) -> np.ndarray:
    """An amorphous blob: a closed polygon with a smooth random radius around ``(cx, cy)``."""
    n = 24
    t = np.arange(n) * 2 * math.pi / n
    k = np.arange(1, 4)
    amp = rng.uniform(0.1, 0.35, 3) / k
    phase = rng.uniform(0, 2 * math.pi, 3)
    rad = r * (1 + (amp[:, None] * np.sin(k[:, None] * t[None] + phase[:, None])).sum(0))
    pts = np.stack([cx + rad * np.cos(t), cy + rad * np.sin(t)], -1)
    m = np.zeros((size, size), np.uint8)
    cv2.fillPoly(m, [np.round(pts * 16).astype(np.int32)], 1, lineType=cv2.LINE_8, shift=4)
    return m.astype(bool)


def clutter_mask(kind: str, size: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Mask ``[S, S]`` bool and RGB float ``[S, S, 3]`` of one clutter stuff class."""
    mask = np.zeros((size, size), bool)
    colour = np.zeros((size, size, 3), np.float32)  # only read under ``mask``; zeros keep the shading finite
    if kind == "blobs":
        for _ in range(int(rng.integers(1, 5))):
            m = _blob_mask(size, *rng.uniform(0, size, 2), rng.uniform(6, 14), rng)
            colour[m] = rng.integers(0, 256, 3)
            mask |= m
    elif kind == "scribbles":
        for _ in range(int(rng.integers(1, 4))):
            steps = int(rng.integers(4, 9))
            p = rng.uniform(0, size, 2)
            heading = rng.uniform(0, 2 * math.pi)
            pts = [p.copy()]
            for _ in range(steps):
                heading += rng.normal(0, 0.9)
                p = p + rng.uniform(6, 14) * np.array([math.cos(heading), math.sin(heading)])
                pts.append(p.copy())
            m = np.zeros((size, size), np.uint8)
            cv2.polylines(m, [np.round(np.array(pts)).astype(np.int32)], False, 1,
                          thickness=int(rng.integers(3, 6)), lineType=cv2.LINE_8)
            m = m.astype(bool)
            colour[m] = rng.integers(0, 256, 3)
            mask |= m
    elif kind == "fragments":
        tex = stuff_texture(("stripes", "checker", "clouds", "grain")[int(rng.integers(4))], size, rng)
        for _ in range(int(rng.integers(1, 4))):
            mask |= _blob_mask(size, *rng.uniform(0, size, 2), rng.uniform(6, 13), rng)
        colour[:] = tex
    elif kind == "specks":
        c = rng.integers(0, 256, 3)
        m = np.zeros((size, size), np.uint8)
        for _ in range(int(rng.integers(10, 30))):
            cv2.circle(m, tuple(int(v) for v in rng.integers(0, size, 2)), int(rng.integers(2, 5)), 1, -1)
        mask = m.astype(bool)
        colour[:] = c
    else:
        raise KeyError(f"unknown clutter {kind!r}")
    return mask, colour
