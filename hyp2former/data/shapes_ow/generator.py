"""Procedural open-world panoptic dataset ``shapes_ow`` (COCO panoptic format).

Each image is a textured background split into one or two *stuff* regions, with 2–6
*thing* shapes of random colour, scale and rotation drawn on top (later shapes occlude
earlier ones). Shape carries the class; colour does not. The class list (and the hierarchy in
``hyp2former/data/hierarchies/shapes_ow.yaml``) is read from ``categories.json`` beside this
file:

* stuff: ``stripes``, ``checker``, ``noise`` (texture classes);
* things in three super-categories, three known classes each, plus one held-out *unknown*
  class per super-category that belongs there by shape: polygon (triangle, square,
  pentagon | hexagon), round (circle, ring, half_disc | crescent), block (plus, tee, ell |
  letter_h).

Splits: ``train`` and ``val_closed`` never contain an unknown shape; in ``val_open`` every
image holds at least one, and its GT labels each of them ``unknown`` (one thing category,
``UNKNOWN_ID``) with the original class kept in ``original_category_id``.

Output is byte-identical for the same seed and version: every image draws from its own
``numpy.random.default_rng([seed, split, index])`` and PNGs are written without timestamps.
"""

from __future__ import annotations

import json
import math
import os
import shutil
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

__all__ = [
    "GENERATOR_VERSION",
    "SPLITS",
    "ShapesOWSpec",
    "load_categories",
    "generate_split",
    "generate_shapes_ow",
    "id2rgb",
]

GENERATOR_VERSION = 1
CATEGORIES_FILE = Path(__file__).with_name("categories.json")
SPLIT_CODES = {"train": 0, "val_closed": 1, "val_open": 2}
SPLITS = tuple(SPLIT_CODES)
MIN_VISIBLE_FRACTION = 0.35  # an occluded shape keeps at least this share of its pixels
MIN_VISIBLE_PIXELS = 30


@dataclass(frozen=True)
class ShapesOWSpec:
    """Size of a generated copy. The defaults are the copy the model zoo is trained on."""

    seed: int = 0
    image_size: int = 128
    num_images: tuple[tuple[str, int], ...] = (("train", 4000), ("val_closed", 200), ("val_open", 200))
    min_things: int = 2
    max_things: int = 6
    min_scale: float = 12.0  # shape radius in px
    max_scale: float = 26.0

    def count(self, split: str) -> int:
        return dict(self.num_images)[split]

    def fingerprint(self) -> str:
        return json.dumps({"version": GENERATOR_VERSION, **self.__dict__}, sort_keys=True)


def load_categories() -> dict:
    """The category table: ``{"things": [...], "stuff": [...], "unknown": {...}}``."""
    with open(CATEGORIES_FILE) as f:
        return json.load(f)


def id2rgb(ids: np.ndarray) -> np.ndarray:
    """Panoptic segment ids ``[H, W]`` -> COCO panoptic RGB ``[H, W, 3]`` uint8."""
    ids = ids.astype(np.int64)
    return np.stack([ids % 256, ids // 256 % 256, ids // 65536 % 256], -1).astype(np.uint8)


# ----------------------------------------------------------------- shapes (unit polygons)
def _regular(n: int, phase: float = 0.0) -> np.ndarray:
    t = phase + np.arange(n) * 2 * math.pi / n
    return np.stack([np.cos(t), np.sin(t)], -1)


def _star(points: int, inner: float) -> np.ndarray:
    t = np.arange(2 * points) * math.pi / points
    r = np.where(np.arange(2 * points) % 2 == 0, 1.0, inner)
    return np.stack([r * np.cos(t), r * np.sin(t)], -1)


def _arc(a0: float, a1: float, r: float, n: int = 48) -> np.ndarray:
    t = np.linspace(a0, a1, n)
    return np.stack([r * np.cos(t), r * np.sin(t)], -1)


def _bars(rects: list[tuple[float, float, float, float]]) -> list[np.ndarray]:
    return [np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]]) for x0, y0, x1, y1 in rects]


def shape_polygons(kind: str) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Unit-size outline of a shape: (filled polygons, hole polygons) in ``[-1, 1]²``."""
    holes: list[np.ndarray] = []
    if kind == "triangle":
        polys = [_regular(3, -math.pi / 2)]
    elif kind == "square":
        polys = [_regular(4, math.pi / 4) * math.sqrt(2) * 0.8]
    elif kind == "pentagon":
        polys = [_regular(5, -math.pi / 2)]
    elif kind == "hexagon":
        polys = [_regular(6)]
    elif kind == "circle":
        polys = [_arc(0, 2 * math.pi, 1.0, 64)]
    elif kind == "ring":
        polys, holes = [_arc(0, 2 * math.pi, 1.0, 64)], [_arc(0, 2 * math.pi, 0.55, 48)]
    elif kind == "half_disc":
        polys = [_arc(0, math.pi, 1.0, 48) + np.array([0.0, -0.4])]
    elif kind == "crescent":
        outer = _arc(-math.pi / 2, math.pi / 2, 1.0, 48)
        inner = _arc(math.pi / 2, -math.pi / 2, 1.0, 48) * np.array([0.45, 1.0])
        polys = [np.concatenate([outer, inner])]
    elif kind == "plus":
        polys = _bars([(-1, -0.3, 1, 0.3), (-0.3, -1, 0.3, 1)])
    elif kind == "tee":
        polys = _bars([(-1, -1, 1, -0.45), (-0.3, -1, 0.3, 1)])
    elif kind == "ell":
        polys = _bars([(-0.8, -1, -0.2, 1), (-0.8, 0.45, 0.9, 1)])
    elif kind == "letter_h":
        polys = _bars([(-0.9, -1, -0.35, 1), (0.35, -1, 0.9, 1), (-0.9, -0.25, 0.9, 0.25)])
    elif kind == "star":
        polys = [_star(5, 0.45)]
    else:
        raise KeyError(f"unknown shape kind {kind!r}")
    return polys, holes


def _draw_shape(size: int, kind: str, cx: float, cy: float, r: float, angle: float) -> np.ndarray:
    polys, holes = shape_polygons(kind)
    rot = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
    mask = np.zeros((size, size), np.uint8)
    shift = 4  # sub-pixel precision of cv2.fillPoly

    def to_px(p: np.ndarray) -> np.ndarray:
        q = (p @ rot.T) * r + np.array([cx, cy])
        return np.round(q * (1 << shift)).astype(np.int32)

    cv2.fillPoly(mask, [to_px(p) for p in polys], 1, lineType=cv2.LINE_8, shift=shift)
    if holes:
        cv2.fillPoly(mask, [to_px(p) for p in holes], 0, lineType=cv2.LINE_8, shift=shift)
    return mask.astype(bool)


# ----------------------------------------------------------------- stuff textures
def _texture(kind: str, size: int, rng: np.random.Generator) -> np.ndarray:
    c0 = rng.integers(0, 256, 3).astype(np.float32)
    c1 = rng.integers(0, 256, 3).astype(np.float32)
    yy, xx = np.mgrid[0:size, 0:size].astype(np.float32)
    if kind == "stripes":
        th = rng.uniform(0, math.pi)
        period = rng.uniform(6, 14)
        t = (np.sin((xx * math.cos(th) + yy * math.sin(th)) * 2 * math.pi / period) > 0)
        t = t.astype(np.float32)
    elif kind == "checker":
        cell = int(rng.integers(5, 11))
        t = (((xx // cell) + (yy // cell)) % 2).astype(np.float32)
    elif kind == "noise":
        small = rng.random((size // 8, size // 8)).astype(np.float32)
        t = cv2.resize(small, (size, size), interpolation=cv2.INTER_CUBIC).clip(0, 1)
    else:
        raise KeyError(f"unknown texture {kind!r}")
    return c0 * (1 - t[..., None]) + c1 * t[..., None]


def _render(spec: ShapesOWSpec, split: str, index: int, cats: dict) -> tuple[np.ndarray, np.ndarray, list[dict]]:
    """One image: RGB ``[S, S, 3]`` uint8, segment ids ``[S, S]`` and segments_info."""
    rng = np.random.default_rng([spec.seed, SPLIT_CODES[split], index])
    s = spec.image_size
    stuff = cats["stuff"]
    things = cats["things"]
    unknowns = cats["held_out"]
    image = np.zeros((s, s, 3), np.float32)
    ids = np.zeros((s, s), np.int64)
    segments: list[dict] = []

    # Background: one or two stuff regions split by a random line.
    n_regions = 1 if rng.random() < 0.3 else 2
    kinds = rng.choice(len(stuff), size=n_regions, replace=False)
    yy, xx = np.mgrid[0:s, 0:s]
    if n_regions == 1:
        regions = [np.ones((s, s), bool)]
    else:
        th = rng.uniform(0, 2 * math.pi)
        off = rng.uniform(-0.25, 0.25) * s
        side = (xx - s / 2) * math.cos(th) + (yy - s / 2) * math.sin(th) > off
        regions = [side, ~side]
    for k, region in zip(kinds, regions):
        cat = stuff[int(k)]
        image[region] = _texture(cat["name"], s, rng)[region]
        seg_id = len(segments) + 1
        ids[region] = seg_id
        segments.append({"id": seg_id, "category_id": cat["id"], "iscrowd": 0})

    # Things, drawn in order; the open split forces at least one unknown.
    n_things = int(rng.integers(spec.min_things, spec.max_things + 1))
    pool = list(things)
    picks = []
    for _ in range(n_things - (split == "val_open")):
        src = unknowns if split == "val_open" and rng.random() < 0.25 else pool
        picks.append(src[int(rng.integers(len(src)))])
    if split == "val_open":  # drawn last, on top: never occluded away
        picks.append(unknowns[int(rng.integers(len(unknowns)))])
    drawn: list[tuple[int, np.ndarray]] = []
    for cat in picks:
        r = rng.uniform(spec.min_scale, spec.max_scale)
        cx, cy = rng.uniform(r * 0.6, s - r * 0.6, 2)
        mask = _draw_shape(s, cat["name"], cx, cy, r, rng.uniform(0, 2 * math.pi))
        if mask.sum() < MIN_VISIBLE_PIXELS:
            continue
        colour = rng.integers(0, 256, 3).astype(np.float32)
        shade = rng.uniform(0.85, 1.15, (s, s, 1)).astype(np.float32)
        image[mask] = (colour * shade)[mask].clip(0, 255)
        seg_id = len(segments) + 1
        ids[mask] = seg_id
        seg = {"id": seg_id, "category_id": cat["id"], "iscrowd": 0}
        segments.append(seg)
        drawn.append((seg_id, mask))

    # Drop segments that occlusion reduced below the visibility threshold (-> VOID).
    keep = []
    for seg in segments:
        area = int((ids == seg["id"]).sum())
        full = next((m.sum() for sid, m in drawn if sid == seg["id"]), area)
        if area == 0 or (area < MIN_VISIBLE_FRACTION * full or area < MIN_VISIBLE_PIXELS):
            ids[ids == seg["id"]] = 0
            continue
        keep.append(seg)
    # Renumber segment ids 1.. and finish segments_info (bbox, area).
    final_ids = np.zeros_like(ids)
    infos = []
    for new_id, seg in enumerate(keep, start=1):
        m = ids == seg["id"]
        final_ids[m] = new_id
        ys, xs = np.nonzero(m)
        infos.append(
            {
                **seg,
                "id": new_id,
                "area": int(m.sum()),
                "bbox": [int(xs.min()), int(ys.min()), int(xs.max() - xs.min() + 1),
                         int(ys.max() - ys.min() + 1)],
            }
        )
    noise = rng.normal(0, 4, image.shape).astype(np.float32)
    return (image + noise).clip(0, 255).astype(np.uint8), final_ids, infos


def _relabel_unknowns(infos: list[dict], cats: dict) -> list[dict]:
    held = {c["id"] for c in cats["held_out"]}
    out = []
    for seg in infos:
        if seg["category_id"] in held:
            seg = {**seg, "original_category_id": seg["category_id"],
                   "category_id": cats["unknown"]["id"]}
        out.append(seg)
    return out


def _categories_json(cats: dict, split: str) -> list[dict]:
    out = [
        {k: c[k] for k in ("id", "name", "supercategory", "isthing", "color")}
        for c in cats["things"] + cats["stuff"]
    ]
    if split == "val_open":
        u = cats["unknown"]
        out.append({k: u[k] for k in ("id", "name", "supercategory", "isthing", "color")})
    return out


def _write_png(path: Path, rgb: np.ndarray) -> None:
    ok, buf = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    if not ok:
        raise OSError(f"could not encode {path}")
    path.write_bytes(buf.tobytes())


def generate_split(root: Path, split: str, spec: ShapesOWSpec) -> Path:
    """Write ``images/<split>/``, ``panoptic/<split>/`` and ``annotations/panoptic_<split>.json``."""
    cats = load_categories()
    img_dir = root / "images" / split
    pan_dir = root / "panoptic" / split
    for d in (img_dir, pan_dir, root / "annotations"):
        d.mkdir(parents=True, exist_ok=True)
    images, annotations = [], []
    for i in range(spec.count(split)):
        image, ids, infos = _render(spec, split, i, cats)
        if split == "val_open":
            infos = _relabel_unknowns(infos, cats)
        stem = f"{split}_{i:06d}"
        _write_png(img_dir / f"{stem}.png", image)
        _write_png(pan_dir / f"{stem}.png", id2rgb(ids))
        images.append({"id": i, "file_name": f"{stem}.png", "width": spec.image_size,
                       "height": spec.image_size})
        annotations.append({"image_id": i, "file_name": f"{stem}.png", "segments_info": infos})
    data = {
        "info": {"description": f"shapes_ow {split}", "generator": spec.fingerprint()},
        "images": images,
        "annotations": annotations,
        "categories": _categories_json(cats, split),
    }
    json_path = root / "annotations" / f"panoptic_{split}.json"
    json_path.write_text(json.dumps(data, sort_keys=True))
    return json_path


def generate_shapes_ow(root: str | os.PathLike, spec: ShapesOWSpec = ShapesOWSpec(), force: bool = False) -> Path:
    """Generate every split under ``root`` unless an identical copy is already there.

    A ``FINGERPRINT`` file records the generator version and spec; a different one (or
    ``force``) regenerates from scratch. Writes into a temporary sibling folder first and
    renames it, so an interrupted run never leaves a half-written dataset behind.
    """
    root = Path(root)
    fp = root / "FINGERPRINT"
    if not force and fp.is_file() and fp.read_text() == spec.fingerprint():
        return root
    tmp = root.with_name(root.name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    for split in SPLITS:
        generate_split(tmp, split, spec)
    (tmp / "FINGERPRINT").write_text(spec.fingerprint())
    shutil.rmtree(root, ignore_errors=True)
    tmp.rename(root)
    return root
