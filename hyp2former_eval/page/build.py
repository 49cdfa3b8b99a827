"""A static results page comparing one or two runs image by image (``tools/results_page.py``,
``python -m hyp2former_eval ... --page DIR``).

Writes ``OUT/index.html`` (opens from disk, no server; :mod:`.render`), ``OUT/pictures/``
(per image the input, the ground truth and each run's overlay, :mod:`.draw`) and
``OUT/page.json`` (the same data for scripts): the run-level table with intervals at the top,
then a row per image with its known and unknown PQ in each run and their paired difference
(:mod:`.data`), sortable and filterable (held-out class, false unknowns, claimed unknowns,
runs that differ, image name).
"""

from __future__ import annotations

import multiprocessing
import os
import shutil
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

from .. import jsonio
from ..bootstrap import Bootstrap
from ..files import PanopticFilesError, load_json, read_annotations
from ..open_set import OpenSetAccumulator
from ..score import score_files
from .data import page_rows, run_table
from .draw import PICTURE_SIZE, D2Drawer, ImagePictures, Palette, draw_pictures, resolve_drawer
from .render import render_page

__all__ = ["Run", "build_page"]

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".webp")


@dataclass(frozen=True)
class Run:
    """One prediction set in the COCO panoptic format (dataset category ids): its name on the
    page, its JSON and its PNG folder."""

    name: str
    pred_json: str
    pred_folder: str


def _input_images(gt: dict, folder: str | None, scored: Sequence, subset: bool) -> dict:
    """Image id -> input image path for the ``scored`` image ids: ``folder / images[].file_name``,
    else the one file under ``folder`` (any depth) with that name or its stem and an image suffix
    (``subset``: the scoring had ``--subset``, which a missing image's message names)."""
    if folder is None:
        return {}
    root = Path(folder)  # a folder: build_page checked it before scoring
    out, index = {}, None
    wanted = {str(i) for i in scored}
    for img in gt.get("images", []):
        if not isinstance(img, dict) or "id" not in img or "file_name" not in img or str(img["id"]) not in wanted:
            continue
        path = root / img["file_name"]
        if not path.is_file():
            if index is None:
                index = {}
                for p in sorted(root.rglob("*")):
                    if p.suffix.lower() in IMAGE_SUFFIXES:
                        index.setdefault(p.name, p)
                        index.setdefault(p.stem, p)
            name = Path(img["file_name"])
            path = index.get(name.name) or index.get(name.stem)
        if path is None:
            hint = "" if subset else ("; with --subset only the images that have predictions are scored and "
                                      "drawn")
            raise PanopticFilesError(f"--images {folder}: no input image for GT image {img['id']} "
                                     f"({img['file_name']}){hint}")
        out[img["id"]] = str(path)
    return out


def _draw_chunk(args: tuple) -> list[dict]:
    items, out_dir, palette, size, drawer = args
    vis = D2Drawer(palette) if drawer == "detectron2" else None
    return [draw_pictures(item, out_dir, palette, size, drawer, vis) for item in items]


def _progress(what: str, done: int, total: int, start: float) -> None:
    elapsed = time.perf_counter() - start
    rate = done / elapsed if elapsed > 0 else 0.0
    eta = (total - done) / rate if rate > 0 else 0.0
    print(f"[page] {what}: {done}/{total} images, {rate:.1f} img/s, ETA {eta:.0f} s", flush=True)


def build_page(gt_json: str, gt_folder: str, runs: Sequence[Run], output: str, images: str | None = None,
               unknown: int | str | None = "unknown", bootstrap: int = 1000, seed: int = 0, ci: float = 0.95,
               size: int = PICTURE_SIZE, page_size: int = 25, drawer: str = "opencv", workers: int | None = None,
               title: str | None = None, scored: dict[str, OpenSetAccumulator] | None = None,
               subset: bool = False) -> dict:
    """Score ``runs`` (one or two) against the GT, draw every image and write the page.

    Args:
        gt_json, gt_folder: the ground truth (COCO panoptic).
        runs: the prediction sets; differences are the second − the first.
        output: the page's folder (``index.html``, ``pictures/``, ``page.json``).
        images: the input images' folder (named as the GT JSON's ``images``); ``None``: the
            overlays are drawn on grey and the input column is left out.
        unknown: the ``unknown`` category (name or id; ``None``: closed world).
        bootstrap, seed, ci: resamples of the run-level intervals (0: none).
        size: each picture's longer side, pixels (default: the size the page shows).
        page_size: rows per page of the table.
        drawer: ``opencv`` / ``detectron2`` / ``auto`` (:func:`~.draw.resolve_drawer`).
        workers: processes for scoring and drawing (default: all cores).
        scored: accumulators already made for some runs, by name (the evaluator's own run).
        subset: score only the GT images that have a prediction (every run must then predict the
            same images).

    Returns:
        ``{"page", "images", "runs", "drawer", "seconds", "score_s", "draw_s", "bytes"}``.

    Raises:
        PanopticFilesError: bad or missing inputs (the evaluator's messages), runs of different
            images, a missing input image, a page folder that is one of the inputs.
    """
    if not 1 <= len(runs) <= 2:
        raise PanopticFilesError(f"a results page compares one or two runs, got {len(runs)}")
    if len({r.name for r in runs}) != len(runs):
        raise PanopticFilesError(f"two runs named {runs[0].name!r}: give each its own name")
    out = Path(output)
    inputs = [Path(p).resolve() for p in (gt_folder, *(r.pred_folder for r in runs), *([images] if images else []))]
    if out.resolve() in inputs:
        raise PanopticFilesError(f"the page folder {output} is one of the inputs: give the page its own folder")
    drawer = resolve_drawer(drawer)
    if size < 16 or page_size < 1:
        raise PanopticFilesError(f"--size {size} / --page-size {page_size}: a picture needs 16 px or more, a page "
                                 "a row")
    start = time.perf_counter()
    gt = load_json(gt_json, "GT")
    gt_anns = read_annotations(gt, gt_json, "GT")
    if images is not None and not Path(images).is_dir():
        raise PanopticFilesError(f"--images {images} is not a folder (the input images, named as the GT JSON's "
                                 "'images' entries)")
    accs = []
    for r in runs:
        acc = (scored or {}).get(r.name)
        if acc is None:
            acc, _ = score_files(gt_json, gt_folder, r.pred_json, r.pred_folder, unknown=unknown, workers=workers,
                                 subset=subset)
        accs.append(acc)
    ids = [img for img, _, _ in accs[0].per_image]
    for r, a in zip(runs[1:], accs[1:]):
        if sorted(map(str, (img for img, _, _ in a.per_image))) != sorted(map(str, ids)):
            raise PanopticFilesError(f"run {r.name!r} scores other images than run {runs[0].name!r}: a comparison "
                                     "needs predictions for the same images")
    score_s = time.perf_counter() - start
    pictures_of = _input_images(gt, images, ids, subset)
    spec = accs[0].spec
    boot = Bootstrap(bootstrap, seed, ci) if bootstrap else None
    table = run_table(accs, [r.name for r in runs], boot)
    rows = page_rows(accs, {img: gt_anns[img]["file_name"] for img in ids})

    preds = [read_annotations(load_json(r.pred_json, "prediction"), r.pred_json, "prediction") for r in runs]
    notes = [{img: a.notes[i] for i, (img, _, _) in enumerate(a.per_image)} for a in accs]
    items = []
    for i, img in enumerate(ids):
        ga = gt_anns[img]
        items.append(ImagePictures(
            stem=f"{i:05d}", image=pictures_of.get(img), gt_png=str(Path(gt_folder) / ga["file_name"]),
            gt_segments=ga["segments_info"],
            runs=[(str(Path(r.pred_folder) / p[img]["file_name"]), p[img]["segments_info"], n[img])
                  for r, p, n in zip(runs, preds, notes)]))
    palette = Palette.from_categories(gt["categories"], spec.unknown, spec.held_out)
    pic_dir = out / "pictures"
    if pic_dir.is_dir():  # a page written here before: its pictures go (nothing else is kept there)
        shutil.rmtree(pic_dir)
    pic_dir.mkdir(parents=True)
    workers = (os.cpu_count() or 1) if workers is None else workers
    chunk = max(1, min(16, len(items) // max(1, 4 * workers) or 1))
    tasks = [(items[i:i + chunk], str(pic_dir), palette, size, drawer) for i in range(0, len(items), chunk)]
    draw_start, last, done = time.perf_counter(), time.perf_counter(), 0
    files: list[dict] = []

    def collect(part: list[dict]) -> None:
        nonlocal last, done
        files.extend(part)
        done += len(part)
        if time.perf_counter() - last >= 10 or done == len(items):
            _progress(f"drawing with {drawer}", done, len(items), draw_start)
            last = time.perf_counter()

    if workers <= 1 or len(tasks) <= 1:
        for t in tasks:
            collect(_draw_chunk(t))
    else:
        # detectron2's Visualizer calls torch: its workers are spawned, as a fork of a process
        # whose torch (OpenMP) threads have run hangs in the child's first parallel region; the
        # OpenCV drawer's are forked (no start-up imports)
        context = multiprocessing.get_context("spawn") if drawer == "detectron2" else None
        with ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
            for part in pool.map(_draw_chunk, tasks):
                collect(part)
    draw_s = time.perf_counter() - draw_start
    for row, drawn in zip(rows, files):
        row["pictures"], row["size"] = drawn["files"], drawn["size"]
    names = [r.name for r in runs]
    data = {
        "title": title or (f"{names[-1]} against {names[0]}" if len(runs) > 1 else names[0])
        + f" on {Path(gt_json).name}",
        "about": f"{len(rows)} images; ground truth {_shown_path(gt_json)}; "
                 + "; ".join(f"{r.name}: {_shown_path(r.pred_json)}" for r in runs) + f"; drawn with {drawer}",
        "runs": names, "table": table, "rows": rows, "page_size": int(page_size), "pictures_dir": "pictures",
        "has_input": bool(pictures_of),
        "classes": sorted({c for row in rows for c in row["classes"]}),
    }
    out.mkdir(parents=True, exist_ok=True)
    (out / "index.html").write_text(render_page(data))
    (out / "page.json").write_text(jsonio.dumps(data, indent=1, sort_keys=True))
    size_bytes = sum(p.stat().st_size for p in out.rglob("*") if p.is_file())
    return {"page": str(out / "index.html"), "images": len(rows), "runs": names, "drawer": drawer,
            "seconds": time.perf_counter() - start, "score_s": score_s, "draw_s": draw_s, "bytes": size_bytes}


def _shown_path(path: str) -> str:
    """``path`` as the page names it: relative to the working directory when inside it."""
    p = Path(path).resolve()
    try:
        return str(p.relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)
