"""Run a model on images, a video or a camera and draw its open-set panoptic prediction.

    python tools/demo.py --config-file zoo://shapes_ow/hyp2former_mnv2 --input IMG|FOLDER [...] \
        --output DIR [--confidence-threshold 0.3] [--opts KEY VALUE ...]
    python tools/demo.py --config-file ... --video-input clip.mp4 --output DIR
    python tools/demo.py --config-file ... --webcam [DEVICE] --output DIR [--max-frames N]

As detectron2's demo: ``--config-file`` is a YAML path (then set ``MODEL.WEIGHTS`` in
``--opts``) or ``zoo://NAME`` (the zoo model's config, weights and tuned settings);
``--confidence-threshold`` is the known queries' minimum score
(``MODEL.MASK_FORMER.TEST.OBJECT_MASK_THRESHOLD``; default: the config's). Outputs:

* per image: ``<stem>_overlay.png`` (known segments in class colours, unknown ones in red with
  outlines), ``<stem>_panoptic.png`` (COCO panoptic RGB ids) and ``<stem>_segments.json``
  (one entry per segment: id, class name, isthing, unknown, score, area); with
  ``--opts MODEL.HYP2FORMER.MINING.ANOMALY_MAP dense`` (or ``segment``) also
  ``<stem>_anomaly.png`` (the overlay and the anomaly map as a heat map, side by side) and
  ``<stem>_anomaly_map.png`` (the map itself: 16-bit, each score's float16 bits: what
  ``python -m hyp2former_eval --anomaly-maps`` reads);
* per video or camera stream: ``<stem>_overlay.mp4`` (the overlays, the input's frame rate) and
  ``<stem>_segments.jsonl`` (one line per frame). A camera is a device index (default 0) or a
  device path; the machine needs no screen (opencv-python-headless): frames go to the files.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np

from hyp2former_eval.command import command_parser, run_command
from hyp2former_eval.files import write_anomaly_png
from hyp2former_eval.user_errors import MissingInputError

# The model's modules (torch, detectron2) are imported by the functions that run it, so that the
# command's --help answers at once (hyp2former_eval.early_help).
if TYPE_CHECKING:
    from .predictor import Predictor

IMAGE_EXTS = {".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp"}


def list_inputs(inputs: list[str]) -> list[Path]:
    paths: list[Path] = []
    for item in inputs:
        p = Path(item)
        if p.is_dir():
            paths += sorted(q for q in p.iterdir() if q.suffix.lower() in IMAGE_EXTS)
        elif p.is_file():
            paths.append(p)
        else:
            raise MissingInputError(f"--input {item}: no such file or folder")
    if not paths:
        raise MissingInputError(f"--input {inputs}: no images found")
    return paths


def predict(predictor: Predictor, image: np.ndarray) -> tuple[np.ndarray, np.ndarray, list[dict], np.ndarray | None]:
    """``image`` ``[H, W, 3]`` in the config's format -> (overlay RGB, segment ids ``[H, W]``,
    segment entries, the anomaly map ``[H, W]`` or ``None`` when the model gives none)."""
    from .predictor import class_name, draw_panoptic

    cfg = predictor.cfg
    out = predictor(image)
    pan, segments = out["panoptic_seg"]
    amap = out["anomaly_map"].float().cpu().numpy() if "anomaly_map" in out else None
    meta = predictor.metadata
    unknown_id = getattr(meta, "unknown_contiguous_id", None)
    rgb = image[..., ::-1] if cfg.INPUT.FORMAT == "BGR" else image
    scale = max(1.0, 384 / max(rgb.shape[:2]))
    overlay = draw_panoptic(rgb, pan, segments, meta, unknown_id, scale=scale)
    info = [{"id": s["id"], "category_id": s["category_id"], "class": class_name(meta, s["category_id"]),
             "isthing": s["isthing"], "unknown": s["category_id"] == unknown_id, "score": round(s["score"], 4),
             "area": s["area"], "query": s.get("query")} for s in segments]
    return overlay, pan.cpu().numpy(), info, amap


def run(predictor: Predictor, path: Path, out_dir: Path) -> dict:
    from hyp2former_runtime.panoptic_codec import id2rgb

    from .data.dataset_mappers.dataset_mapper import read_image_checked
    from .predictor import draw_anomaly

    image = read_image_checked(str(path), predictor.cfg.INPUT.FORMAT)
    overlay, pan, info, amap = predict(predictor, image)
    stem = path.stem
    cv2.imwrite(str(out_dir / f"{stem}_overlay.png"), np.ascontiguousarray(overlay[..., ::-1]))
    if amap is not None:
        rgb = image[..., ::-1] if predictor.cfg.INPUT.FORMAT == "BGR" else image
        both = np.concatenate([overlay, draw_anomaly(rgb, amap, overlay.shape[:2])], axis=1)
        cv2.imwrite(str(out_dir / f"{stem}_anomaly.png"), np.ascontiguousarray(both[..., ::-1]))
        write_anomaly_png(out_dir / f"{stem}_anomaly_map.png", amap)
    cv2.imwrite(str(out_dir / f"{stem}_panoptic.png"), id2rgb(pan)[..., ::-1])
    (out_dir / f"{stem}_segments.json").write_text(json.dumps({"image": str(path), "segments": info}, indent=1))
    return {"image": str(path), "segments": len(info), "unknown": sum(s["unknown"] for s in info)}


def run_stream(predictor: Predictor, source: str | int, stem: str, out_dir: Path, max_frames: int = 0) -> dict:
    """Every frame of a video file or camera ``source`` (at most ``max_frames``; 0: all) ->
    ``<stem>_overlay.mp4`` and ``<stem>_segments.jsonl``."""
    cap = cv2.VideoCapture(source)
    if not cap.isOpened():
        raise FileNotFoundError(f"cannot open video or camera {source!r}")
    fps = cap.get(cv2.CAP_PROP_FPS) or 0.0
    fps = fps if 0 < fps < 1000 else 30.0
    writer, frames, unknown = None, 0, 0
    with open(out_dir / f"{stem}_segments.jsonl", "w") as log:
        while not max_frames or frames < max_frames:
            ok, bgr = cap.read()
            if not ok:
                break
            image = bgr if predictor.cfg.INPUT.FORMAT == "BGR" else np.ascontiguousarray(bgr[..., ::-1])
            overlay, _, info, _ = predict(predictor, image)
            if writer is None:
                h, w = overlay.shape[:2]
                writer = cv2.VideoWriter(str(out_dir / f"{stem}_overlay.mp4"), cv2.VideoWriter_fourcc(*"mp4v"),
                                         fps, (w, h))
            writer.write(np.ascontiguousarray(overlay[..., ::-1]))
            log.write(json.dumps({"frame": frames, "segments": info}) + "\n")
            unknown += sum(s["unknown"] for s in info)
            frames += 1
    cap.release()
    if writer is not None:
        writer.release()
    if frames == 0:
        raise ValueError(f"{source!r}: no frame could be read")
    return {"source": str(source), "frames": frames, "unknown": unknown}


def parser() -> argparse.ArgumentParser:
    ap = command_parser("python tools/demo.py", __doc__)
    ap.add_argument("--config-file", required=True)
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--input", nargs="+", help="images or folders of images")
    src.add_argument("--video-input", help="a video file")
    src.add_argument("--webcam", nargs="?", const="0", help="a camera: device index (default 0) or path")
    ap.add_argument("--output", required=True, help="output folder")
    ap.add_argument("--confidence-threshold", type=float, default=None,
                    help="minimum score of a known query (MODEL.MASK_FORMER.TEST.OBJECT_MASK_THRESHOLD); "
                         "default: the config's")
    ap.add_argument("--max-frames", type=int, default=0, help="video / camera: stop after N frames (0: all)")
    ap.add_argument("--opts", nargs=argparse.REMAINDER, default=[], help="KEY VALUE config overrides")
    return ap


def _main(args: argparse.Namespace) -> int:
    from .model_zoo import load_config
    from .predictor import Predictor

    if args.confidence_threshold is not None and not 0.0 <= args.confidence_threshold <= 1.0:
        parser().error(f"--confidence-threshold must be in [0, 1], got {args.confidence_threshold}")
    opts = list(args.opts)
    if args.confidence_threshold is not None:
        opts += ["MODEL.MASK_FORMER.TEST.OBJECT_MASK_THRESHOLD", str(args.confidence_threshold)]
    cfg = load_config(args.config_file, opts)
    out_dir = Path(args.output)
    out_dir.mkdir(parents=True, exist_ok=True)
    predictor = Predictor(cfg)
    if args.input:
        for p in list_inputs(args.input):
            r = run(predictor, p, out_dir)
            print(f"{r['image']}: {r['segments']} segments, {r['unknown']} unknown", flush=True)
        return 0
    if args.video_input:
        source: str | int = args.video_input
        stem = Path(args.video_input).stem
    else:
        source = int(args.webcam) if args.webcam.isdigit() else args.webcam
        stem = "webcam"
    r = run_stream(predictor, source, stem, out_dir, args.max_frames)
    video = out_dir / f"{stem}_overlay.mp4"
    print(f"{r['source']}: {r['frames']} frames, {r['unknown']} unknown segments -> {video}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """``python tools/demo.py``: the exit status (bad input: one ``error:`` line, status 2)."""
    return run_command(parser(), _main, argv)
