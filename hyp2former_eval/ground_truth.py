"""The one check of a panoptic ground truth: an id map (a decoded PNG) against its
``segments_info`` and what it must agree with. The file evaluator, the detectron2 evaluator and
the training mapper all call :func:`check_ground_truth`; each error is one sentence naming the
file, the image and the field.
"""

from __future__ import annotations

from collections.abc import Collection, Mapping, Sequence

import numpy as np

from .user_errors import UserInputError

__all__ = ["PanopticFilesError", "check_ground_truth"]


class PanopticFilesError(UserInputError, ValueError):
    """The GT or prediction files are inconsistent; the message names the file."""


def check_ground_truth(
    shape: tuple[int, ...],
    segments: Sequence[dict],
    *,
    png: str,
    where: str = "",
    size: tuple[int, int] | None = None,
    size_of: str = "the JSON's images entry says",
    fix: str = "",
    categories: Collection[int] | None = None,
    pixels: Mapping[int, int] | np.ndarray | None = None,
    error: type[Exception] = PanopticFilesError,
) -> None:
    """Raise ``error`` where a GT id map and its segments disagree.

    Args:
        shape: the id map's ``(H, W)``.
        segments: its ``segments_info`` (``id``, ``category_id``, optional ``area``).
        png: the PNG's path, for the message; ``where``: what names the image (a JSON and an
            image id), put first.
        size: the ``(H, W)`` the map must have; ``size_of`` says where it comes from (``"its
            image x.png is"``) and ``fix`` how to repair a mismatch.
        categories: the category ids a segment may have (``None``: not checked).
        pixels: ``{segment id: pixels}`` counted in the map (an
            :class:`~hyp2former_eval.pq.Overlaps`' ``gt_png_area``): every listed ``area`` must
            equal it (panopticapi trusts the JSON; a wrong area gives SQ above 100 %). An id map
            itself is counted here (a sort of its pixels: the evaluators pass their counts).
    """
    lead = f"{where}: " if where else ""
    if size is not None and tuple(shape[:2]) != tuple(size):
        raise error(f"{lead}the GT PNG {png} is {shape[1]}x{shape[0]}, {size_of} {size[1]}x{size[0]} (width x "
                    f"height)" + (f"; {fix}" if fix else ""))
    ids = [s["id"] for s in segments]
    if len(set(ids)) != len(ids):
        dup = sorted({i for i in ids if ids.count(i) > 1})
        raise error(f"{lead}segments_info lists GT segment id(s) {dup} more than once")
    if categories is not None:
        for seg in segments:
            if seg["category_id"] not in categories:
                # a segment of an unlisted category would drop out of every total: a silent wrong number
                raise error(f"{lead}segments_info segment {seg['id']} has category_id {seg['category_id']}, which is "
                            "not in the GT categories")
    if isinstance(pixels, np.ndarray):
        ids_, counts = np.unique(pixels, return_counts=True)
        pixels = dict(zip(ids_.tolist(), counts.tolist()))
    if pixels is not None:
        for seg in segments:
            if "area" in seg and int(seg["area"]) != pixels.get(seg["id"], 0):
                raise error(f"{lead}GT segment {seg['id']} has area {seg['area']} in the JSON but "
                            f"{pixels.get(seg['id'], 0)} pixels in the PNG {png}")
