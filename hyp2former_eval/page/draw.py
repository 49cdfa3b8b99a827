"""The results page's pictures of one image: the input, its ground truth and each run's overlay,
unknowns in red, false unknowns outlined in yellow, claimed unknowns (a GT unknown a predicted
known segment took) outlined in magenta on the run that claimed it.

Drawn with the runtime's OpenCV drawing (``drawer="opencv"``, :mod:`.drawing`, the default) or
detectron2's ``Visualizer`` (``"detectron2"``); ``"auto"`` picks detectron2 where installed.
Every picture is scaled so that its longer side is ``size`` pixels (segment maps
nearest-neighbour) and written as JPEG.
"""

from __future__ import annotations

import importlib.util
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from ..drawing import UNKNOWN_BGR, category_color, draw_segments, label, outline
from ..files import read_id_png
from ..ground_truth import PanopticFilesError

__all__ = ["CLAIMED_BGR", "DRAWERS", "FALSE_UNKNOWN_BGR", "PICTURE_SIZE", "UNKNOWN_BGR", "ImagePictures", "Palette",
           "draw_pictures", "resolve_drawer"]

DRAWERS = ("auto", "detectron2", "opencv")
FALSE_UNKNOWN_BGR = (0, 230, 255)  # yellow
CLAIMED_BGR = (255, 0, 255)  # magenta
JPEG_QUALITY = 70  # make demo's page (300 images x 4 pictures at 256 px): 13 MB; at 88, 22 MB
# The pictures' longer side: the page shows them at most this wide (assets/page.css, `#rows img`).
PICTURE_SIZE = 256


def resolve_drawer(drawer: str) -> str:
    """``auto`` -> ``detectron2`` when it imports here, else ``opencv``; an explicit
    ``detectron2`` that is not installed is an error."""
    if drawer not in DRAWERS:
        raise PanopticFilesError(f"--drawer {drawer!r}: one of {', '.join(DRAWERS)}")
    have = importlib.util.find_spec("detectron2") is not None
    if drawer == "detectron2" and not have:
        raise PanopticFilesError("--drawer detectron2: detectron2 is not installed here (--drawer opencv draws "
                                 "with OpenCV alone)")
    return ("detectron2" if have else "opencv") if drawer == "auto" else drawer


@dataclass(frozen=True)
class Palette:
    """The categories as the pictures need them: id -> name, id -> RGB, thing ids, the
    ``unknown`` id and held-out class id -> name."""

    names: dict[int, str]
    colors: dict[int, tuple[int, int, int]]
    things: frozenset[int]
    unknown: int | None
    held_out: dict[int, str] = field(default_factory=dict)

    @classmethod
    def from_categories(cls, categories: list[dict], unknown: int | None, held_out: dict[int, str]) -> Palette:
        """From a COCO panoptic ``categories`` list (their ``color`` where given)."""
        colors = {int(c["id"]): tuple(int(v) for v in c["color"][:3]) if c.get("color") else
                  category_color(int(c["id"])) for c in categories}
        if unknown is not None:
            colors[unknown] = (255, 0, 0)
        return cls({int(c["id"]): str(c["name"]) for c in categories}, colors,
                   frozenset(int(c["id"]) for c in categories if c.get("isthing")), unknown, dict(held_out))


@dataclass(frozen=True)
class ImagePictures:
    """One image's pictures to draw: where to read (``image``: the input or ``None``; the GT
    PNG and segments; per run its PNG, segments and the accumulator's notes) and the stem of
    the files to write (``<out>/<stem>_input.jpg``, ``_gt.jpg``, ``_run<k>.jpg``)."""

    stem: str
    image: str | None
    gt_png: str
    gt_segments: list[dict]
    runs: list[tuple[str, list[dict], dict]]


def _resize(a: np.ndarray, shape: tuple[int, int], nearest: bool) -> np.ndarray:
    """An image (``nearest=False``) or a segment-id map ``[H, W]`` (nearest: ids are never mixed;
    indexing, as OpenCV resizes no 32-bit unsigned maps) at ``shape``."""
    if a.shape[:2] == shape:
        return a
    if nearest:
        rows = np.minimum((np.arange(shape[0]) + 0.5) * a.shape[0] / shape[0], a.shape[0] - 1).astype(np.intp)
        cols = np.minimum((np.arange(shape[1]) + 0.5) * a.shape[1] / shape[1], a.shape[1] - 1).astype(np.intp)
        return a[rows[:, None], cols[None, :]]
    interp = cv2.INTER_AREA if a.shape[0] > shape[0] else cv2.INTER_LINEAR
    return cv2.resize(a, (shape[1], shape[0]), interpolation=interp)


def _segments(segments: list[dict], palette: Palette, gt: bool) -> list[dict]:
    out = []
    for s in segments:
        cat = int(s["category_id"])
        unknown = cat == palette.unknown
        name = palette.names.get(cat, str(cat))
        if unknown and gt and s.get("original_category_id") is not None:
            name = f"unknown: {palette.held_out.get(int(s['original_category_id']), s['original_category_id'])}"
        out.append({"id": s["id"], "category_id": cat, "unknown": unknown, "name": name,
                    "isthing": cat in palette.things or unknown})
    return out


class D2Drawer:
    """detectron2's Visualizer with metadata made from the palette (contiguous ids in id order)."""

    def __init__(self, palette: Palette) -> None:
        from detectron2.data.catalog import Metadata

        ids = sorted(palette.names)
        self.contiguous = {c: i for i, c in enumerate(ids)}
        names = [palette.names[c] for c in ids]
        colors = [list(palette.colors[c]) for c in ids]
        self.metadata = Metadata(name="hyp2former_results_page").set(
            thing_classes=names, stuff_classes=names, thing_colors=colors, stuff_colors=colors)

    def draw(self, image_bgr: np.ndarray, pan: np.ndarray, segs: list[dict],
             marks: list[tuple[np.ndarray, tuple[int, int, int], str]]) -> np.ndarray:
        import torch
        from detectron2.utils.visualizer import ColorMode, Visualizer

        vis = Visualizer(image_bgr[..., ::-1], self.metadata, scale=1.0, instance_mode=ColorMode.IMAGE)
        known = [{"id": s["id"], "category_id": self.contiguous[s["category_id"]], "isthing": s["isthing"]}
                 for s in segs if not s["unknown"]]
        shown = pan.copy()
        for s in segs:
            if s["unknown"]:
                shown[shown == s["id"]] = 0
        if known:
            vis.draw_panoptic_seg(torch.from_numpy(shown.astype(np.int64)), known, alpha=0.5)
        for s in segs:
            if s["unknown"]:
                vis.draw_binary_mask(pan == s["id"], color=(1.0, 0.0, 0.0), edge_color=(1.0, 0.0, 0.0),
                                     text=s["name"] or None, alpha=0.45)
        for mask, bgr, text in marks:
            rgb = tuple(v / 255 for v in bgr[::-1])
            vis.draw_binary_mask(mask, color=rgb, edge_color=rgb, text=text or None, alpha=0.0)
        return vis.output.get_image()[..., ::-1]


def _draw_opencv(image_bgr: np.ndarray, pan: np.ndarray, segs: list[dict], palette: Palette,
                 marks: list[tuple[np.ndarray, tuple[int, int, int], str]]) -> np.ndarray:
    out = draw_segments(image_bgr, pan, segs, palette.colors)
    thick = max(2, round(min(out.shape[:2]) / 150))
    for mask, bgr, _ in marks:
        outline(out, mask, bgr, thick)
    for mask, bgr, text in marks:
        if text:
            label(out, text, mask, bgr)
    return out


def draw_pictures(item: ImagePictures, out_dir: str, palette: Palette, size: int, drawer: str,
                  visualizer: D2Drawer | None = None) -> dict:
    """Draw and write ``item``'s pictures; returns ``{"files": {"input"?, "gt", "run0", ...: file
    name}, "size": [h, w]}`` (the pictures' size)."""
    gt = read_id_png(item.gt_png)
    h, w = gt.shape
    scale = size / max(h, w)
    shape = (max(1, round(h * scale)), max(1, round(w * scale)))
    if item.image is not None:
        image = cv2.imread(item.image, cv2.IMREAD_COLOR)
        if image is None:
            raise PanopticFilesError(f"could not read the input image {item.image}")
        if image.shape[:2] != (h, w):
            raise PanopticFilesError(f"the input image {item.image} is {image.shape[1]}x{image.shape[0]}, its GT PNG "
                                     f"{item.gt_png} {w}x{h}")
        base = _resize(image, shape, nearest=False)
    else:
        base = np.full(shape + (3,), 96, np.uint8)
    if drawer == "detectron2" and visualizer is None:
        visualizer = D2Drawer(palette)

    def render(pan: np.ndarray, segs: list[dict], marks: list) -> np.ndarray:
        if drawer == "detectron2":
            return visualizer.draw(base, pan, segs, marks)
        return _draw_opencv(base, pan, segs, palette, marks)

    gt_small = _resize(gt, shape, nearest=True)
    files: dict[str, str] = {}

    def write(key: str, picture: np.ndarray) -> None:
        name = f"{item.stem}_{key}.jpg"
        if not cv2.imwrite(str(Path(out_dir) / name), picture, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY]):
            raise PanopticFilesError(f"could not write {Path(out_dir) / name}")
        files[key] = name

    if item.image is not None:
        write("input", base)
    write("gt", render(gt_small, _segments(item.gt_segments, palette, gt=True), []))
    for k, (png, segments, notes) in enumerate(item.runs):
        pred = read_id_png(png)
        if pred.shape != gt.shape:
            raise PanopticFilesError(f"the prediction PNG {png} is {pred.shape[1]}x{pred.shape[0]}, the GT PNG "
                                     f"{item.gt_png} {w}x{h}")
        pred_small = _resize(pred, shape, nearest=True)
        false = {pid for pid, _ in notes.get("false_unknowns", [])}
        # a false unknown is labelled as such instead of "unknown"; a claimed unknown is outlined
        # only (the known segment that took it keeps its own label)
        marks = [(pred_small == pid, FALSE_UNKNOWN_BGR, "false unknown") for pid in sorted(false)]
        marks += [(gt_small == gid, CLAIMED_BGR, "") for gid in notes.get("claimed", [])]
        segs = [dict(s, name="") if s["id"] in false else s for s in _segments(segments, palette, gt=False)]
        write(f"run{k}", render(pred_small, segs, marks))
    return {"files": files, "size": [shape[0], shape[1]]}

