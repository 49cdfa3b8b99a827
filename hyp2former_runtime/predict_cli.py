"""``python -m hyp2former_runtime MODEL_DIR IMAGE... --output DIR``: run an exported model on
image files; writes COCO panoptic PNGs (``panoptic/``), ``predictions.json`` (dataset category
ids, the input of ``python -m hyp2former_eval``), for a model exported with a dense anomaly map
(``MODEL.HYP2FORMER.MINING.ANOMALY_MAP``, any value but ``segment``) the maps (``anomaly/<stem>.png``,
16-bit float16 bit patterns: ``python -m hyp2former_eval --anomaly-maps DIR/anomaly``), with ``--smiyc DATASET --method
NAME`` the same maps as a SegmentMeIfYouCan submission (``DIR/anomaly_p/NAME/DATASET/<frame>.hdf5``,
:mod:`.smiyc`; needs h5py) and, with ``--draw``, overlays (``drawn/``). A folder is read with its
subfolders under ``--recursive`` (Lost&Found's ``leftImg8bit/test/<scene>/``). Needs NumPy, OpenCV
and the export's engine only.

``--gt-json GT.json`` (the dataset's panoptic JSON) writes each image under the dataset's own image
id, matched by file name with each family's naming rule (:mod:`.image_ids`), so that
``python -m hyp2former_eval`` and ``tools/results_page.py`` score the predictions against that
ground truth; without it, an image's id is its file stem."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from hyp2former_eval.command import command_parser, run_command
from hyp2former_eval.drawing import draw_segments
from hyp2former_eval.files import write_anomaly_png
from hyp2former_eval.user_errors import CommandError

from .errors import ModelFolderError
from .image_ids import ImageIdError, match_image_ids
from .predictions import PredictionWriter
from .runtime import PanopticRuntime
from .smiyc import frame_id, submission_path, write_frame


def draw(image_bgr: np.ndarray, result: dict, colors: dict[int, tuple[int, int, int]]) -> np.ndarray:
    """The image with each segment blended in its class colour and labelled with its class name
    (as ``tools/demo.py`` labels them); unknowns outlined in red (:func:`hyp2former_eval.drawing.
    draw_segments`, which the results page draws with where detectron2 is absent)."""
    return draw_segments(image_bgr, result["panoptic_seg"], result["segments_info"], colors)


def parser() -> argparse.ArgumentParser:
    ap = command_parser("python -m hyp2former_runtime", __doc__)
    ap.add_argument("model", help="export folder (graphs + runtime.json)")
    ap.add_argument("images", nargs="+", help="image files (or one folder of images)")
    ap.add_argument("--output", required=True, help="output folder")
    ap.add_argument("--draw", action="store_true", help="also write overlays to OUTPUT/drawn/")
    ap.add_argument("--threads", type=int, default=None, help="intra-op threads (default: the engine's)")
    ap.add_argument("--providers", nargs="*", default=None,
                    help="ONNX Runtime execution providers, in order (default: CPUExecutionProvider)")
    ap.add_argument("--gt-json", metavar="JSON",
                    help="the dataset's panoptic JSON: write its image ids (matched by file name), so that the "
                         "predictions score against it; default: each image's file stem")
    ap.add_argument("--recursive", action="store_true", help="a folder's images in its subfolders too")
    ap.add_argument("--smiyc", metavar="DATASET",
                    help="also write a SegmentMeIfYouCan submission for this benchmark dataset name "
                         "(LostAndFound-test, ObstacleTrack-test, AnomalyTrack-test): OUTPUT/anomaly_p/METHOD/DATASET/")
    ap.add_argument("--method", default="Hyp2Former", help="the method's name in the submission (default Hyp2Former)")
    return ap


def main(argv: list[str] | None = None) -> int:
    """``python -m hyp2former_runtime``: the exit status (bad input: one ``error:`` line, status 2)."""
    return run_command(parser(), _main, argv)


def _main(args: argparse.Namespace) -> int:
    import cv2

    files = [Path(p) for p in args.images]
    if len(files) == 1 and files[0].is_dir():
        found = files[0].rglob("*") if args.recursive else files[0].iterdir()
        files = sorted(p for p in found if p.is_file() and p.suffix.lower() in (".png", ".jpg", ".jpeg", ".webp"))
        if not files:
            hint = "" if args.recursive else " (--recursive reads its subfolders)"
            print(f"error: no images in {args.images[0]}{hint}", file=sys.stderr)
            return 2
    missing = [str(p) for p in files if not p.is_file()]
    if missing:
        print(f"error: no such image file(s): {missing}", file=sys.stderr)
        return 2
    gt_images: dict[str, dict] = {}
    if args.gt_json:
        try:
            gt_images = match_image_ids(files, args.gt_json)
        except ImageIdError as e:
            raise CommandError(str(e)) from e
    try:
        runtime = PanopticRuntime(args.model, providers=args.providers, threads=args.threads)
    except ModelFolderError as e:
        if args.debug:
            raise
        raise CommandError(str(e)) from e
    out = Path(args.output)
    if args.smiyc:
        if "anomaly" not in runtime.spec["postprocess_outputs"]:
            print(f"error: {args.model} gives no anomaly map; export it with --opts "
                  "MODEL.HYP2FORMER.MINING.ANOMALY_MAP MAP for --smiyc (MAP: dense, hierarchy, rba, max_softmax "
                  "or max_logit)", file=sys.stderr)
            return 2
        ids: dict[str, Path] = {}
        for p in files:  # two images of one frame id would overwrite each other's file
            clash = ids.setdefault(frame_id(p), p)
            if clash != p:
                print(f"error: {clash} and {p} have one SegmentMeIfYouCan frame id, {frame_id(p)!r}", file=sys.stderr)
                return 2
        submission_path(out, args.method, args.smiyc, files[0])  # the names are checked before any work
    writer = PredictionWriter(out, runtime.dataset_ids())
    if args.draw:
        (out / "drawn").mkdir(parents=True, exist_ok=True)
    start, last = time.perf_counter(), 0.0
    for i, path in enumerate(files, 1):
        image = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if image is None:
            print(f"error: {path} is not an image OpenCV can read", file=sys.stderr)
            return 2
        entry = gt_images.get(str(path))
        if entry is not None and {"height", "width"} <= set(entry) and \
                image.shape[:2] != (int(entry["height"]), int(entry["width"])):
            raise CommandError(f"{path} is {image.shape[1]}x{image.shape[0]}, image {entry['id']!r} of --gt-json "
                               f"{args.gt_json} {entry['width']}x{entry['height']}: not the dataset's image")
        result = runtime(image)
        image_id = path.stem if entry is None else entry["id"]
        writer.add(image_id, str(path), result["panoptic_seg"], result["segments_info"])
        if "anomaly_map" in result:
            write_anomaly_png(out / "anomaly" / f"{path.stem}.png", result["anomaly_map"])
            if args.smiyc:
                write_frame(submission_path(out, args.method, args.smiyc, path), result["anomaly_map"])
        if args.draw:
            cv2.imwrite(str(out / "drawn" / f"{path.stem}.png"), draw(image, result, runtime.colors()))
        now = time.perf_counter() - start
        if now - last >= 5.0 or i == len(files):
            rate = i / now
            print(f"[runtime] {i}/{len(files)} images, {rate:.2f} img/s, ETA {(len(files) - i) / rate:.0f} s",
                  flush=True)
            last = now
    print(f"[runtime] wrote {writer.write()} and {writer.png_dir}/ ({len(files)} images)")
    if args.smiyc:
        print(f"[runtime] SegmentMeIfYouCan submission: {out / 'anomaly_p' / args.method / args.smiyc}/ "
              f"({len(files)} frames)")
    return 0
