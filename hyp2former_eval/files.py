"""The files of an evaluation, read and written: COCO panoptic PNGs as segment-id maps
(:func:`read_id_png`, the one reader of the training mapper, the data check and the evaluators),
anomaly-map PNGs (:func:`write_anomaly_png`, :func:`read_anomaly_png`: 16-bit, score = the float16
whose bit pattern the value is, the benchmark's precision; or 8-bit, value / 255), JSON files and a
COCO panoptic JSON's annotations, every field a scorer reads checked (:func:`read_annotations`).
Scoring them is :mod:`.score`; the deployment runtime writes its maps with this module alone.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import cv2
import numpy as np

from .ground_truth import PanopticFilesError
from .score_bins import F16_ONE, bin_value, quantise

__all__ = ["PanopticFilesError", "load_json", "read_annotations", "read_anomaly_png", "read_id_png",
           "write_anomaly_png"]


def write_anomaly_png(path: str | os.PathLike, scores: np.ndarray) -> None:
    """An anomaly map ``[H, W]`` in ``[0, 1]`` as a 16-bit grayscale PNG holding each score's float16 bit
    pattern (:func:`~.score_bins.quantise`: the precision the metrics use; 0 black, 1.0 = 15,360)."""
    q = quantise(scores)
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), q):
        raise PanopticFilesError(f"could not write the anomaly map {path}")


def read_anomaly_png(path: str | os.PathLike) -> np.ndarray:
    """An anomaly-map PNG -> scores ``[H, W]`` float64 in ``[0, 1]`` (16-bit: float16 bit patterns,
    :func:`write_anomaly_png`'s; 8-bit: value / 255)."""
    im = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if im is None:
        raise PanopticFilesError(f"could not read the anomaly map {path} (a grayscale PNG named as its prediction PNG)")
    if im.ndim != 2 or im.dtype not in (np.uint8, np.uint16):
        raise PanopticFilesError(f"the anomaly map {path} is {im.dtype} with shape {im.shape}: one channel of 8 or "
                                 "16 bits is a score map")
    if im.dtype == np.uint8:
        return im.astype(np.float64) / 255.0
    if int(im.max(initial=0)) > F16_ONE:
        raise PanopticFilesError(f"the anomaly map {path} holds values above {F16_ONE} (float16 1.0): a 16-bit map "
                                 "holds each score's float16 bit pattern (write_anomaly_png)")
    return bin_value(im)


def read_id_png(path: str | os.PathLike) -> np.ndarray:
    """COCO panoptic PNG -> segment ids ``[H, W]`` uint32 (``R + 256 G + 256² B``): the decoded
    bytes are laid out as little-endian 32-bit words (R, G, B, 0), no arithmetic per pixel."""
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise PanopticFilesError(f"could not read panoptic PNG {path}")
    words = np.zeros(bgr.shape[:2] + (4,), np.uint8)
    for dst, src in ((0, 2), (1, 1), (2, 0)):
        words[..., dst] = bgr[..., src]
    return words.view("<u4")[..., 0]


def load_json(path: str | os.PathLike, what: str) -> dict:
    """A JSON file (``what`` names it in the errors: ``GT``, ``prediction``)."""
    try:
        with open(path) as f:
            return json.load(f)
    except FileNotFoundError as e:
        raise PanopticFilesError(f"{what} JSON {path} does not exist") from e
    except json.JSONDecodeError as e:
        raise PanopticFilesError(f"{what} JSON {path} is not valid JSON: {e}") from e


def read_annotations(data: object, path: str | os.PathLike, what: str) -> dict:
    """``{image_id: annotation}`` of a COCO panoptic JSON, every field a scorer reads checked."""
    if not isinstance(data, dict):
        raise PanopticFilesError(f"{what} JSON {path}: the top level is a {type(data).__name__}; expected an "
                                 "object with an 'annotations' list (COCO panoptic format)")
    anns = data.get("annotations")
    if not isinstance(anns, list):
        raise PanopticFilesError(f"{what} JSON {path} has no 'annotations' list")
    out = {}
    for i, a in enumerate(anns):
        if not isinstance(a, dict):
            raise PanopticFilesError(f"{what} JSON {path}: annotations[{i}] is a {type(a).__name__}, not an object")
        image = a.get("image_id", f"at annotations[{i}]")
        for field in ("image_id", "file_name", "segments_info"):
            if field not in a:
                raise PanopticFilesError(f"{what} JSON {path}: image {image} has no '{field}'")
        if not isinstance(a["segments_info"], list):
            raise PanopticFilesError(f"{what} JSON {path}: image {image}: 'segments_info' is not a list")
        for j, seg in enumerate(a["segments_info"]):
            missing = [f for f in ("id", "category_id") if not isinstance(seg, dict) or f not in seg]
            if missing:
                raise PanopticFilesError(f"{what} JSON {path}: image {image}: segments_info[{j}] has no "
                                         f"{', '.join(map(repr, missing))}")
        out[a["image_id"]] = a
    return out
