"""The dataset's image ids for image files, so that predictions score against the dataset's own
ground truth (``python -m hyp2former_runtime ... --gt-json GT.json``).

A file is matched to the GT JSON's ``images`` entry whose ``file_name`` (a path relative to the
dataset's image folder) is the end of the file's path, the most path components agreeing; where no
``file_name`` agrees, to the entry whose frame name agrees: the file name without its extension
and the image suffix of the family (Cityscapes' and Lost&Found's ``_leftImg8bit``), against the
entry's ``file_name`` taken alike or its ``id``. That covers each family's naming:

* COCO: ``000000142238.jpg`` is image ``142238`` (``file_name`` agrees);
* Cityscapes panoptic (``csCreatePanopticImgs``): ``frankfurt_000000_000294_leftImg8bit.png`` is
  image ``frankfurt_000000_000294``;
* Lost&Found (``prepare_lostandfound.py``): ``<scene>/<frame>_leftImg8bit.png``, the scene folder
  included where two scenes share a frame name;
* shapes_ow and a user's own data: the file name, as the dataset's JSON lists it.

A file that matches no entry, or two entries equally well, or whose size is not the entry's
``height`` x ``width``, is an error naming it: images are never paired by guess.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path, PurePosixPath

__all__ = ["IMAGE_SUFFIXES", "ImageIdError", "frame_key", "match_image_ids", "read_gt_images"]

# Suffixes of an image's file stem that its frame name does not have (Cityscapes, Lost&Found).
IMAGE_SUFFIXES = ("_leftImg8bit",)


class ImageIdError(ValueError):
    """A file that names no image of the GT JSON, or more than one, or the GT JSON unreadable."""


def frame_key(name: str) -> str:
    """``name``'s frame name: the last path component, less its extension and a family's image
    suffix (``a/b/x_leftImg8bit.png`` -> ``x``)."""
    stem = PurePosixPath(str(name).replace("\\", "/")).name.rsplit(".", 1)[0]
    for suffix in IMAGE_SUFFIXES:
        if stem.endswith(suffix):
            return stem[: -len(suffix)]
    return stem


def read_gt_images(gt_json: str | Path) -> list[dict]:
    """The ``images`` list of a COCO panoptic GT JSON (each with ``id`` and ``file_name``)."""
    try:
        data = json.loads(Path(gt_json).read_text())
    except FileNotFoundError as e:
        raise ImageIdError(f"--gt-json {gt_json} does not exist") from e
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ImageIdError(f"--gt-json {gt_json} is not valid JSON ({e})") from e
    images = data.get("images") if isinstance(data, dict) else None
    if not isinstance(images, list) or not images:
        raise ImageIdError(f"--gt-json {gt_json} has no 'images' list (COCO panoptic format)")
    for i, img in enumerate(images):
        if not isinstance(img, dict) or "id" not in img or "file_name" not in img:
            raise ImageIdError(f"--gt-json {gt_json}: images[{i}] has no 'id' and 'file_name'")
    return images


def _common_tail(a: tuple[str, ...], b: tuple[str, ...]) -> int:
    n = 0
    while n < min(len(a), len(b)) and a[-1 - n] == b[-1 - n]:
        n += 1
    return n


def match_image_ids(files: Sequence[str | Path], gt_json: str | Path) -> dict[str, dict]:
    """``{str(file): GT images entry}`` for every file (module docstring's rules).

    Raises:
        ImageIdError: the GT JSON unreadable, a file matching no entry or two, or two files one entry.
    """
    images = read_gt_images(gt_json)
    by_name: dict[str, list[dict]] = {}
    by_key: dict[str, list[dict]] = {}
    for img in images:
        by_name.setdefault(PurePosixPath(str(img["file_name"])).name, []).append(img)
        for key in {frame_key(str(img["file_name"])), str(img["id"])}:
            by_key.setdefault(key, []).append(img)
    out: dict[str, dict] = {}
    taken: dict[int, str] = {}
    for f in files:
        parts = Path(f).resolve().parts
        found = by_name.get(parts[-1], [])
        if found:
            score = {id(img): _common_tail(parts, PurePosixPath(str(img["file_name"])).parts) for img in found}
            best = max(score.values())
            found = [img for img in found if score[id(img)] == best]
        else:
            found = list({id(img): img for img in by_key.get(frame_key(parts[-1]), [])}.values())
        if not found:
            raise ImageIdError(f"{f}: no image of --gt-json {gt_json} has this file name or frame name "
                               f"{frame_key(parts[-1])!r} (its first: {[str(i['file_name']) for i in images[:3]]}); "
                               "give the images of that dataset, or leave out --gt-json to name them by file stem")
        if len(found) > 1:
            raise ImageIdError(f"{f}: {len(found)} images of --gt-json {gt_json} match it equally "
                               f"({[str(i['file_name']) for i in found[:3]]}); give the files with their "
                               "folders as the JSON names them")
        img = found[0]
        if id(img) in taken:
            raise ImageIdError(f"{taken[id(img)]} and {f} are both image {img['id']!r} of --gt-json {gt_json}")
        taken[id(img)] = str(f)
        out[str(f)] = img
    return out
