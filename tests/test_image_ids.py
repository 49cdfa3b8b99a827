"""The runtime's ``--gt-json``: image files matched to a dataset's image ids by each family's
naming rule (``hyp2former_runtime/image_ids.py``), and never paired by guess."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from hyp2former_runtime.image_ids import ImageIdError, frame_key, match_image_ids


def _gt(tmp_path: Path, images: list[dict]) -> Path:
    path = tmp_path / "gt.json"
    path.write_text(json.dumps({"images": images, "annotations": [], "categories": []}))
    return path


def _files(root: Path, *names: str) -> list[Path]:
    out = []
    for n in names:
        p = root / n
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(b"")
        out.append(p)
    return out


def test_coco_ids_are_integers_matched_by_file_name(tmp_path):
    gt = _gt(tmp_path, [{"id": 142238, "file_name": "000000142238.jpg"}, {"id": 5, "file_name": "000000000005.jpg"}])
    files = _files(tmp_path / "val2017", "000000142238.jpg", "000000000005.jpg")
    got = match_image_ids(files, gt)
    assert [got[str(f)]["id"] for f in files] == [142238, 5]


def test_cityscapes_frames_drop_the_leftimg8bit_suffix(tmp_path):
    """csCreatePanopticImgs names the image ``<frame>_gtFine_leftImg8bit.png`` and its id ``<frame>``."""
    gt = _gt(tmp_path, [{"id": "frankfurt_000000_000294",
                         "file_name": "frankfurt_000000_000294_gtFine_leftImg8bit.png"}])
    (f,) = _files(tmp_path / "leftImg8bit/val/frankfurt", "frankfurt_000000_000294_leftImg8bit.png")
    assert match_image_ids([f], gt)[str(f)]["id"] == "frankfurt_000000_000294"
    assert frame_key("a/b/x_leftImg8bit.png") == "x"


def test_lostandfound_scenes_are_told_apart_by_their_folder(tmp_path):
    gt = _gt(tmp_path, [{"id": 0, "file_name": "01_a/x_000001_000010_leftImg8bit.png"},
                        {"id": 1, "file_name": "02_b/x_000001_000010_leftImg8bit.png"}])
    files = _files(tmp_path / "leftImg8bit/test", "02_b/x_000001_000010_leftImg8bit.png",
                   "01_a/x_000001_000010_leftImg8bit.png")
    got = match_image_ids(files, gt)
    assert [got[str(f)]["id"] for f in files] == [1, 0]


def test_shapes_ow_and_own_data_by_the_json_file_name(tmp_path):
    gt = _gt(tmp_path, [{"id": 0, "file_name": "val_open_000000.png"}, {"id": 1, "file_name": "val_open_000001.png"}])
    files = _files(tmp_path / "images/val_open", "val_open_000001.png")
    assert match_image_ids(files, gt)[str(files[0])]["id"] == 1


@pytest.mark.parametrize("case,needle", [
    ("none", "no image of --gt-json"),
    ("ambiguous", "match it equally"),
    ("twice", "are both image"),
])
def test_files_that_name_no_image_or_two_are_refused(tmp_path, case, needle):
    if case == "none":
        gt = _gt(tmp_path, [{"id": 0, "file_name": "a.png"}])
        files = _files(tmp_path, "b.png")
    elif case == "ambiguous":
        gt = _gt(tmp_path, [{"id": 0, "file_name": "s1/a.png"}, {"id": 1, "file_name": "s2/a.png"}])
        files = _files(tmp_path / "flat", "a.png")
    else:
        gt = _gt(tmp_path, [{"id": 0, "file_name": "a.png"}])
        files = _files(tmp_path, "a.png", "x/a.png")
    with pytest.raises(ImageIdError, match=needle):
        match_image_ids(files, gt)
