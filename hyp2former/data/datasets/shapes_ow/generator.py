"""Procedural open-world panoptic dataset ``shapes_ow`` (COCO panoptic format), version 2.

Version 2 is built so that the paper's mechanism can be tested on it (DESIGN §11). Its design
rules were fixed before any model was trained on it, and ``tests/test_shapes_ow.py`` asserts
each of them:

1. **Taxonomy** (``categories.json`` beside this file; hierarchies ``shapes_ow.yaml`` (H4),
   ``shapes_ow_h3.yaml`` and ``shapes_ow_h5.yaml`` over the same classes). Five thing families
   of four known classes, each family defined by a silhouette trait that its held-out class
   shares:

   * ``polygon`` (convex, straight edges): triangle, square, rhombus, rectangle | trapezoid;
   * ``round`` (outline of circular / elliptic arcs, at most one straight cut): circle,
     ellipse, half_disc, quarter_disc | crescent;
   * ``block`` (union of axis-aligned bars of one width): plus, tee, ell, letter_h | zigzag;
   * ``star`` (radial spikes): star4, star5, star6, star8 | star3;
   * ``frame`` (hollow outline of a convex shape): ring, square_frame, diamond_frame,
     oval_frame | triangle_frame.

   Eight stuff classes in three groups: ``pattern`` (stripes, checker), ``natural`` (clouds,
   grain) and ``clutter`` (blobs, scribbles, fragments, specks), so ``background`` has real
   structure and no node of H4 has a single child.
2. **Unknowns chosen by a rule stated in advance**, not by model behaviour: each family's
   held-out class has a best-aligned mask IoU (:func:`best_aligned_iou`: equal area, centroids
   aligned, maximised over rotation and ±25 % scale) of at most :data:`DISTINCTNESS_BOUND` with
   every known class of its family. Two *out-of-taxonomy* held-out classes, ``wave`` (a thin
   sinusoidal band) and ``bolt`` (a zig-zag lightning polygon), share no family's trait and
   stay within the same bound against every known class (the Lost&Found case). The
   ``kind`` field of a held-out class (``within`` / ``outside``) lets every table report the
   two kinds apart.
3. **Sources of false unknowns, in every split**: amorphous clutter labelled as stuff (solid
   ``blobs``, thick ``scribbles``, ``fragments`` of a foreign texture, scattered ``specks``),
   2–4 background regions with irregular (noise-warped Voronoi) borders, and appearance
   variation inside every stuff class (colours, period, angle, scale drawn per region). They
   are evaluated segments (never VOID), so an ``unknown`` predicted on them is a false
   positive.
4. **Splits**: ``train`` and ``val_closed`` never contain a held-out shape; ``val_open_tune``
   (the only split on which any mining setting may be chosen) and ``val_open`` (report only)
   hold at least one unknown per image, half of the forced ones of each kind, and label each
   ``unknown`` (one thing category, ``UNKNOWN_ID``) with the original class kept in
   ``original_category_id`` and its kind in ``unknown_kind``. Every split draws from its own
   seed stream.

Things: 2–6 shapes (radius 15–30 px) of random colour, scale and rotation per image, drawn on top of the clutter
(later shapes occlude earlier ones). Shape carries the class; colour does not. A segment that
occlusion leaves with less than :data:`MIN_VISIBLE_FRACTION` of its pixels (things) or fewer
than :data:`MIN_VISIBLE_PIXELS` pixels becomes VOID.

Output is byte-identical for the same seed and version: every image draws from its own
``numpy.random.default_rng([seed, split, index])`` and PNGs are written without timestamps.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from hyp2former_runtime.panoptic_codec import id2rgb
from .backgrounds import clutter_mask, stuff_texture, warped_voronoi
from .geometry import best_aligned_iou, draw_shape, shape_polygons

__all__ = [
    "DISTINCTNESS_BOUND",
    "GENERATOR_VERSION",
    "SPLITS",
    "OPEN_SPLITS",
    "ShapesOWSpec",
    "best_aligned_iou",
    "draw_shape",
    "load_categories",
    "generate_split",
    "generate_shapes_ow",
    "shape_polygons",
]

GENERATOR_VERSION = 2
CATEGORIES_FILE = Path(__file__).with_name("categories.json")
SPLIT_CODES = {"train": 0, "val_closed": 1, "val_open": 2, "val_open_tune": 3}
SPLITS = tuple(SPLIT_CODES)
OPEN_SPLITS = ("val_open", "val_open_tune")
MIN_VISIBLE_FRACTION = 0.35  # an occluded thing keeps at least this share of its pixels
MIN_VISIBLE_PIXELS = 30
DISTINCTNESS_BOUND = 0.72  # max best-aligned IoU of a held-out class with a known class it is compared to
P_EXTRA_UNKNOWN = 0.2  # open splits: chance that a non-forced thing is held-out too


@dataclass(frozen=True)
class ShapesOWSpec:
    """Size of a generated copy. The defaults are the copy the model zoo is trained on."""

    seed: int = 0
    image_size: int = 128
    num_images: tuple[tuple[str, int], ...] = (
        ("train", 4000), ("val_closed", 200), ("val_open", 300), ("val_open_tune", 200))
    min_things: int = 2
    max_things: int = 6
    min_scale: float = 15.0  # shape radius in px
    max_scale: float = 30.0

    def count(self, split: str) -> int:
        return dict(self.num_images).get(split, 0)

    def fingerprint(self) -> str:
        return json.dumps({"version": GENERATOR_VERSION, **self.__dict__}, sort_keys=True)


def load_categories() -> dict:
    """The category table: ``{"things": [...], "held_out": [...], "stuff": [...], "unknown": {...}}``."""
    with open(CATEGORIES_FILE) as f:
        return json.load(f)


# ----------------------------------------------------------------- one image
def _render(spec: ShapesOWSpec, split: str, index: int, cats: dict) -> tuple[np.ndarray, np.ndarray, list[dict]]:
    """One image: RGB ``[S, S, 3]`` uint8, segment ids ``[S, S]`` and segments_info."""
    rng = np.random.default_rng([spec.seed, SPLIT_CODES[split], index])
    s = spec.image_size
    regions_cls = [c for c in cats["stuff"] if not c.get("clutter")]
    clutter_cls = [c for c in cats["stuff"] if c.get("clutter")]
    image = np.zeros((s, s, 3), np.float32)
    ids = np.zeros((s, s), np.int64)
    segments: list[dict] = []
    stuff_segment: dict[int, int] = {}  # category id -> segment id (one segment per stuff class)

    def paint_stuff(cat: dict, mask: np.ndarray, pixels: np.ndarray) -> None:
        if cat["id"] not in stuff_segment:
            stuff_segment[cat["id"]] = len(segments) + 1
            segments.append({"id": len(segments) + 1, "category_id": cat["id"], "iscrowd": 0})
        image[mask] = pixels[mask]
        ids[mask] = stuff_segment[cat["id"]]

    # Background: 2-4 regions with warped borders, each a region stuff class (own appearance).
    n_regions = int(rng.integers(2, 5))
    labels = warped_voronoi(s, n_regions, rng)
    for r in range(n_regions):
        cat = regions_cls[int(rng.integers(len(regions_cls)))]
        paint_stuff(cat, labels == r, stuff_texture(cat["name"], s, rng))
    # Clutter: 0-2 clutter classes, under the things.
    n_clutter = int(rng.choice([0, 1, 2], p=[0.2, 0.5, 0.3]))
    for k in rng.choice(len(clutter_cls), size=n_clutter, replace=False):
        cat = clutter_cls[int(k)]
        mask, pixels = clutter_mask(cat["name"], s, rng)
        shade = rng.uniform(0.85, 1.15, (s, s, 1)).astype(np.float32)
        paint_stuff(cat, mask, (pixels * shade).clip(0, 255))

    # Things, drawn in order; the open splits force at least one unknown (drawn last, on top).
    held = cats["held_out"]
    by_kind = {k: [c for c in held if c["kind"] == k] for k in ("within", "outside")}
    is_open = split in OPEN_SPLITS
    n_things = int(rng.integers(spec.min_things, spec.max_things + 1))
    picks = []
    for _ in range(n_things - is_open):
        src = held if is_open and rng.random() < P_EXTRA_UNKNOWN else cats["things"]
        picks.append(src[int(rng.integers(len(src)))])
    if is_open:
        pool = by_kind["within" if rng.random() < 0.5 else "outside"]
        picks.append(pool[int(rng.integers(len(pool)))])
    full_area: dict[int, int] = {}
    for cat in picks:
        r = rng.uniform(spec.min_scale, spec.max_scale)
        cx, cy = rng.uniform(r * 0.6, s - r * 0.6, 2)
        mask = draw_shape(s, cat["name"], cx, cy, r, rng.uniform(0, 2 * math.pi))
        if mask.sum() < MIN_VISIBLE_PIXELS:
            continue
        colour = rng.integers(0, 256, 3).astype(np.float32)
        shade = rng.uniform(0.85, 1.15, (s, s, 1)).astype(np.float32)
        image[mask] = (colour * shade)[mask].clip(0, 255)
        seg_id = len(segments) + 1
        ids[mask] = seg_id
        segments.append({"id": seg_id, "category_id": cat["id"], "iscrowd": 0})
        full_area[seg_id] = int(mask.sum())

    # Segments that occlusion reduced below the visibility rule become VOID; renumber 1..
    areas = np.bincount(ids.ravel(), minlength=len(segments) + 1)
    final_ids = np.zeros_like(ids)
    infos = []
    for seg in segments:
        area = int(areas[seg["id"]])
        if area < MIN_VISIBLE_PIXELS or area < MIN_VISIBLE_FRACTION * full_area.get(seg["id"], area):
            continue
        m = ids == seg["id"]
        new_id = len(infos) + 1
        final_ids[m] = new_id
        ys, xs = np.nonzero(m)
        infos.append({**seg, "id": new_id, "area": area,
                      "bbox": [int(xs.min()), int(ys.min()), int(xs.max() - xs.min() + 1),
                               int(ys.max() - ys.min() + 1)]})
    noise = rng.normal(0, 4, image.shape).astype(np.float32)
    return (image + noise).clip(0, 255).astype(np.uint8), final_ids, infos


def _relabel_unknowns(infos: list[dict], cats: dict) -> list[dict]:
    held = {c["id"]: c for c in cats["held_out"]}
    out = []
    for seg in infos:
        if seg["category_id"] in held:
            seg = {**seg, "original_category_id": seg["category_id"],
                   "unknown_kind": held[seg["category_id"]]["kind"], "category_id": cats["unknown"]["id"]}
        out.append(seg)
    return out


def _categories_json(cats: dict, split: str) -> list[dict]:
    keys = ("id", "name", "supercategory", "isthing", "color")
    out = [{**{k: c[k] for k in keys}, **({"clutter": True} if c.get("clutter") else {})}
           for c in cats["things"] + cats["stuff"]]
    if split in OPEN_SPLITS:
        out.append({k: cats["unknown"][k] for k in keys})
    return out


def _write_png(path: Path, rgb: np.ndarray) -> None:
    ok, buf = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    if not ok:
        raise OSError(f"could not encode {path}")
    path.write_bytes(buf.tobytes())


def generate_split(root: Path, split: str, spec: ShapesOWSpec, progress: bool = False) -> Path:
    """Write ``images/<split>/``, ``panoptic/<split>/`` and ``annotations/panoptic_<split>.json``.

    ``progress``: print a line per 10 % of the split to stderr.
    """
    cats = load_categories()
    img_dir = root / "images" / split
    pan_dir = root / "panoptic" / split
    for d in (img_dir, pan_dir, root / "annotations"):
        d.mkdir(parents=True, exist_ok=True)
    images, annotations = [], []
    n = spec.count(split)
    for i in range(n):
        image, ids, infos = _render(spec, split, i, cats)
        if split in OPEN_SPLITS:
            infos = _relabel_unknowns(infos, cats)
        stem = f"{split}_{i:06d}"
        _write_png(img_dir / f"{stem}.png", image)
        _write_png(pan_dir / f"{stem}.png", id2rgb(ids))
        images.append({"id": i, "file_name": f"{stem}.png", "width": spec.image_size,
                       "height": spec.image_size})
        annotations.append({"image_id": i, "file_name": f"{stem}.png", "segments_info": infos})
        if progress and (i + 1) % max(n // 10, 1) == 0:
            print(f"[shapes_ow] {split}: {i + 1}/{n} images", file=sys.stderr, flush=True)
    data = {
        "info": {"description": f"shapes_ow {split}", "generator": spec.fingerprint()},
        "images": images,
        "annotations": annotations,
        "categories": _categories_json(cats, split),
    }
    if split in OPEN_SPLITS:  # what GT unknowns' original_category_id points at (for per-class recall)
        data["held_out_categories"] = [{k: c[k] for k in ("id", "name", "supercategory", "kind")}
                                       for c in cats["held_out"]]
    json_path = root / "annotations" / f"panoptic_{split}.json"
    json_path.write_text(json.dumps(data, sort_keys=True))
    return json_path


def generate_shapes_ow(root: str | os.PathLike, spec: ShapesOWSpec = ShapesOWSpec(), force: bool = False,
                       progress: bool | None = None) -> Path:
    """Generate every split under ``root`` unless an identical copy is already there.

    A ``FINGERPRINT`` file records the generator version and spec; a different one (or
    ``force``) regenerates from scratch. Writes into a temporary sibling folder first and
    renames it, so an interrupted run never leaves a half-written dataset behind. Processes that
    call it at once on the same ``root`` (e.g. two training runs started together on a fresh
    machine) take turns on the lock file ``<root>.lock``: the first generates, the others wait
    and then find the finished copy. ``progress`` (default: when stderr is a terminal or
    ``HYP2FORMER_PROGRESS=1``) prints per-split progress lines.
    """
    root = Path(root)
    fp = root / "FINGERPRINT"

    def present() -> bool:
        return fp.is_file() and fp.read_text() == spec.fingerprint()

    if not force and present():
        return root
    if progress is None:
        progress = sys.stderr.isatty() or os.environ.get("HYP2FORMER_PROGRESS") == "1"
    root.parent.mkdir(parents=True, exist_ok=True)
    with _exclusive(root.with_name(root.name + ".lock")):
        if not force and present():  # made by another process while this one waited
            return root
        tmp = root.with_name(root.name + ".tmp")
        shutil.rmtree(tmp, ignore_errors=True)
        for split in SPLITS:
            if spec.count(split):
                generate_split(tmp, split, spec, progress)
        (tmp / "FINGERPRINT").write_text(spec.fingerprint())
        shutil.rmtree(root, ignore_errors=True)
        tmp.rename(root)
    return root


@contextlib.contextmanager
def _exclusive(lock_path: Path) -> Iterator[None]:
    """Hold an exclusive ``flock`` on ``lock_path`` (POSIX); released when the block ends or the
    process dies. Where ``fcntl`` does not exist (Windows) there is no lock."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        yield
        return
    with open(lock_path, "a") as f:
        fcntl.flock(f.fileno(), fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f.fileno(), fcntl.LOCK_UN)
