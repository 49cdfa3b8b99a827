"""Data preparation: the open-world COCO split builder and the Lost&Found converter."""

import json
import shutil

import numpy as np
import pytest
from detectron2.data import DatasetCatalog
from PIL import Image

from conftest import REPO, TEST_DATA
from hyp2former.data import DatasetMissingError, register_panoptic_dataset
from hyp2former.data.datasets.cityscapes import register_lostandfound
from hyp2former_data.coco import coco_openworld_metadata
from hyp2former_eval.files import read_id_png

SAMPLE = TEST_DATA / "coco_panoptic_sample"


def _script(name):
    """The command ``datasets/<name>.py`` (a thin shim over its library module's ``main``)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(name, REPO / "datasets" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture
def coco_root(tmp_path):
    root = tmp_path / "coco"
    (root / "annotations").mkdir(parents=True)
    shutil.copy(SAMPLE / "annotations" / "panoptic_val2017.json", root / "annotations")
    (root / "val2017").symlink_to(SAMPLE / "val2017")
    (root / "panoptic_val2017").symlink_to(SAMPLE / "panoptic_val2017")
    return root


def test_split_builder_with_a_custom_unknown_list(coco_root, tmp_path, capsys):
    unk = tmp_path / "unknown.txt"
    unk.write_text("# test list\nhorse\n")
    before = (coco_root / "annotations" / "panoptic_val2017.json").read_bytes()
    assert _script("prepare_coco_openworld").main(["--coco-root", str(coco_root), "--unknown-list", str(unk)]) == 0
    ann = coco_root / "annotations"
    assert (ann / "panoptic_val2017.json").read_bytes() == before  # originals untouched
    assert not (ann / "panoptic_train2017_openworld.json").exists()  # val-only root
    op = json.loads((ann / "panoptic_val2017_openworld_open.json").read_text())
    cl = json.loads((ann / "panoptic_val2017_openworld_closed.json").read_text())
    assert [i["id"] for i in op["images"]] == [439180] and [i["id"] for i in cl["images"]] == [142238]
    horse = 19
    segs = op["annotations"][0]["segments_info"]
    unknown = [s for s in segs if s["category_id"] == 201]
    src = json.loads(before)["annotations"]
    horses = [s for a in src if a["image_id"] == 439180 for s in a["segments_info"] if s["category_id"] == horse]
    assert len(unknown) == len(horses) == 12 and any(s["iscrowd"] for s in unknown)  # the crowd one too
    assert all(s["original_category_id"] == horse for s in unknown)
    assert [s["id"] for s in unknown] == [s["id"] for s in horses]  # ids kept: the official PNG still serves
    assert not any(s["category_id"] == horse for s in segs)
    assert {c["name"] for c in op["categories"]} >= {"unknown"} and "horse" not in {c["name"] for c in op["categories"]}
    assert "counts are not checked" in capsys.readouterr().out
    # Deterministic output.
    first = (ann / "panoptic_val2017_openworld_open.json").read_bytes()
    _script("prepare_coco_openworld").main(["--coco-root", str(coco_root), "--unknown-list", str(unk)])
    assert (ann / "panoptic_val2017_openworld_open.json").read_bytes() == first


def test_split_builder_with_the_paper_list(coco_root):
    assert _script("prepare_coco_openworld").main(["--coco-root", str(coco_root)]) == 0
    ann = coco_root / "annotations"
    op = json.loads((ann / "panoptic_val2017_openworld_open.json").read_text())
    cl = json.loads((ann / "panoptic_val2017_openworld_closed.json").read_text())
    assert op["images"] == [] and sorted(i["id"] for i in cl["images"]) == [142238, 439180]
    assert len(cl["categories"]) == 117
    # The prepared val_closed registers and loads with the official PNG folder.
    name = "test_coco_ow_val_closed"
    register_panoptic_dataset(name, coco_openworld_metadata(), coco_root / "val2017", coco_root / "panoptic_val2017",
                              ann / "panoptic_val2017_openworld_closed.json")
    recs = DatasetCatalog.get(name)
    assert len(recs) == 2 and {"file_name", "pan_seg_file_name", "segments_info"} <= set(recs[0])


def test_split_builder_without_annotations_explains(tmp_path, capsys):
    assert _script("prepare_coco_openworld").main(["--coco-root", str(tmp_path)]) == 2
    assert "panoptic_val2017.json" in capsys.readouterr().err


def test_absent_coco_openworld_names_the_path():
    with pytest.raises(DatasetMissingError, match="prepare_coco_openworld"):
        DatasetCatalog.get("coco_2017_val_panoptic_ow_open")


def _lf_tree(root):
    """Two sequences, three frames: instances + road + void, an unlabelled one, no instanceIds."""
    frames = {}
    lab = np.zeros((12, 16), np.uint8)
    lab[6:, :] = 1                       # free space
    lab[7:9, 2:5] = 3                    # obstacle instance A (class 3)
    lab[8:11, 10:13] = 4                 # obstacle instance B (class 4)
    inst = np.zeros((12, 16), np.int32)
    inst[7:9, 2:5] = 3001
    inst[8:11, 10:13] = 4002
    frames[("seqA", "seqA_000001_000010")] = (lab, inst)
    frames[("seqA", "seqA_000001_000020")] = (np.zeros((12, 16), np.uint8), np.zeros((12, 16), np.int32))
    lab3 = np.zeros((12, 16), np.uint8)
    lab3[:, :] = 1
    lab3[1:3, 1:3] = 2
    lab3[5:7, 9:11] = 2  # two components of one obstacle class, no instanceIds file
    frames[("seqB", "seqB_000002_000005")] = (lab3, None)
    for (seq, frame), (lab_, inst_) in frames.items():
        for sub in ("leftImg8bit", "gtCoarse"):
            (root / sub / "test" / seq).mkdir(parents=True, exist_ok=True)
        Image.fromarray(np.zeros((12, 16, 3), np.uint8)).save(root / "leftImg8bit" / "test" / seq /
                                                               f"{frame}_leftImg8bit.png")
        Image.fromarray(lab_).save(root / "gtCoarse" / "test" / seq / f"{frame}_gtCoarse_labelIds.png")
        if inst_ is not None:
            Image.fromarray(inst_).save(root / "gtCoarse" / "test" / seq / f"{frame}_gtCoarse_instanceIds.png")
    return frames


def test_lostandfound_conversion_pixel_by_pixel(tmp_path, capsys):
    root = tmp_path / "lostandfound"
    frames = _lf_tree(root)
    assert _script("prepare_lostandfound").main(["--root", str(root)]) == 0
    assert "2 labelled, 1 without labels skipped" in capsys.readouterr().out
    data = json.loads((root / "annotations" / "panoptic_lostandfound_test_all_obstacles.json").read_text())
    assert data["info"]["protocol"] == "all_obstacles"
    assert [i["file_name"] for i in data["images"]] == ["seqA/seqA_000001_000010_leftImg8bit.png",
                                                        "seqB/seqB_000002_000005_leftImg8bit.png"]
    assert len(data["categories"]) == 20
    for img, ann in zip(data["images"], data["annotations"]):
        seq = img["file_name"].split("/")[0]
        frame = img["file_name"].split("/")[1][: -len("_leftImg8bit.png")]
        lab, inst = frames[(seq, frame)]
        ids = read_id_png(str(root / "panoptic_test_all_obstacles" / ann["file_name"]))
        segs = {s["id"]: s for s in ann["segments_info"]}
        lut = np.zeros(ids.max() + 1, np.int64)
        for sid, seg in segs.items():
            lut[sid] = seg["category_id"]
        cat = lut[ids]
        assert np.array_equal(cat == 7, lab == 1)                 # road
        assert np.array_equal(cat == 201, lab >= 2)               # obstacles -> unknown
        assert np.array_equal(ids == 0, lab == 0)                 # VOID
        unknown = [s for s in segs.values() if s["category_id"] == 201]
        assert len(unknown) == 2
        if inst is not None:
            assert sorted(s["original_category_id"] for s in unknown) == [3, 4]
            for s in unknown:  # each instance exactly one segment
                vals = np.unique(inst[ids == s["id"]])
                assert len(vals) == 1
    # Registered in the Cityscapes label space; loads with unknown segments.
    name = register_lostandfound(root, "test", "all_obstacles", name="test_lostandfound_fixture")
    recs = DatasetCatalog.get(name)
    assert len(recs) == 2
    assert any(s["category_id"] == 20 and s["isthing"] for r in recs for s in r["segments_info"])


def test_lostandfound_missing_tree_explains(tmp_path, capsys):
    assert _script("prepare_lostandfound").main(["--root", str(tmp_path / "none")]) == 2
    assert "DETECTRON2_DATASETS" in capsys.readouterr().err


def test_lostandfound_obstacles_stored_without_instances_stay_apart():
    """Two crates of one class, stored with the plain labelId in instanceIds (cityscapesscripts'
    rule for classes without instances), are two segments; coded instances stay one each."""
    from hyp2former_data.prepare_lostandfound import convert_frame

    lab = np.ones((20, 30), np.int64)
    inst = np.ones((20, 30), np.int64)
    lab[2:6, 2:6] = lab[2:6, 20:26] = 5
    inst[2:6, 2:6] = inst[2:6, 20:26] = 5          # plain labelId: no instance
    lab[10:15, 5:25] = 3
    inst[10:15, 5:15], inst[10:15, 15:25] = 3000, 3001  # two touching coded instances
    _, segs = convert_frame(lab, inst)
    unknown = [s for s in segs if s["category_id"] == 201]
    assert sorted((s["original_category_id"], s["area"]) for s in unknown) == [(3, 50), (3, 50), (5, 16), (5, 24)]
    # no_known-style voiding: an obstacle id in the void set is VOID, not unknown.
    pan, segs = convert_frame(lab, inst, frozenset({5}))
    assert sorted(s["original_category_id"] for s in segs if s["category_id"] == 201) == [3, 3]
    assert (pan[2:6, 2:6] == 0).all()
