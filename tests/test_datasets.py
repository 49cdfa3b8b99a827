import hashlib
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from detectron2.data import DatasetCatalog, MetadataCatalog

from conftest import COCO_CATEGORIES, REPO, TEST_DATA, TINY_PREFIX, TINY_SPEC, tiny_cfg
from hyp2former.data import (
    DatasetFiles,
    DatasetMissingError,
    ImageDecodeError,
    PanopticDatasetMapper,
    generate_shapes_ow,
    panoptic_metadata,
    register_panoptic_dataset,
)
from hyp2former.data.datasets.shapes_ow.generator import load_categories
from hyp2former_eval.files import read_id_png

COCO_SAMPLE = TEST_DATA / "coco_panoptic_sample"


def _tree_digest(root: Path) -> dict:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


def test_generation_is_deterministic(tmp_path):
    a = generate_shapes_ow(tmp_path / "a", TINY_SPEC)
    b = generate_shapes_ow(tmp_path / "b", TINY_SPEC)
    da, db = _tree_digest(a), _tree_digest(b)
    assert len(da) > 3 * 8 and da == db
    # A second call on an existing identical copy does nothing.
    mtime = (a / "FINGERPRINT").stat().st_mtime_ns
    generate_shapes_ow(a, TINY_SPEC)
    assert (a / "FINGERPRINT").stat().st_mtime_ns == mtime


def test_concurrent_generation_waits_for_the_lock_and_reuses_the_copy(tmp_path):
    """Two training runs started together on a fresh machine used to write into the same
    ``.tmp`` folder and one of them crashed; now the second waits on ``<root>.lock`` and then
    finds the first one's copy instead of generating again."""
    from hyp2former.data.datasets.shapes_ow.generator import _exclusive

    root = tmp_path / "shapes_ow"
    code = ("import sys; sys.path.insert(0, sys.argv[1]); "
            "from hyp2former.data.datasets.shapes_ow.generator import ShapesOWSpec, generate_shapes_ow; "
            f"print('imported', flush=True); generate_shapes_ow(sys.argv[2], {TINY_SPEC!r})")
    single = generate_shapes_ow(tmp_path / "single", TINY_SPEC)
    with _exclusive(root.with_name("shapes_ow.lock")):  # this test plays the first generator
        other = subprocess.Popen([sys.executable, "-c", code, str(REPO), str(root)], stdout=subprocess.PIPE,
                                 text=True)
        assert other.stdout.readline().strip() == "imported"
        time.sleep(2.0)  # unlocked, a tiny copy is under way (its .tmp folder exists) well within this
        assert other.poll() is None, "the second generator did not wait for the lock"
        assert not root.exists() and not root.with_name("shapes_ow.tmp").exists()
        shutil.copytree(single, root)
        mtime = (root / "FINGERPRINT").stat().st_mtime_ns
    assert other.wait(timeout=120) == 0
    assert (root / "FINGERPRINT").stat().st_mtime_ns == mtime, "the waiting process generated again"
    assert _tree_digest(root) == _tree_digest(single)


def test_splits_follow_the_open_world_protocol(tiny_root):
    cats = load_categories()
    held = {c["id"] for c in cats["held_out"]}
    unknown = cats["unknown"]["id"]
    DatasetCatalog.get(f"{TINY_PREFIX}_train")  # generates
    for split in ("train", "val_closed"):
        data = json.loads((tiny_root / "annotations" / f"panoptic_{split}.json").read_text())
        used = {s["category_id"] for a in data["annotations"] for s in a["segments_info"]}
        assert not used & (held | {unknown}), split
    data = json.loads((tiny_root / "annotations" / "panoptic_val_open.json").read_text())
    for ann in data["annotations"]:
        unk = [s for s in ann["segments_info"] if s["category_id"] == unknown]
        assert unk, ann["file_name"]
        assert all(s["original_category_id"] in held for s in unk)
    assert len({c["supercategory"] for c in cats["things"]}) >= 3
    assert len(cats["things"]) >= 9 and len(cats["stuff"]) >= 3


def test_gt_against_itself_gives_pq_100(tiny_root):
    from panopticapi.evaluation import pq_compute

    DatasetCatalog.get(f"{TINY_PREFIX}_val_closed")
    js = str(tiny_root / "annotations" / "panoptic_val_closed.json")
    folder = str(tiny_root / "panoptic" / "val_closed")
    res = pq_compute(js, js, folder, folder)
    assert res["All"]["pq"] == pytest.approx(1.0)


def test_metadata_and_unknown_ids(tiny_root):
    meta = MetadataCatalog.get(f"{TINY_PREFIX}_val_open")
    k = len(meta.known_classes)
    assert meta.unknown_contiguous_id == k + 1  # != no-object index K
    assert meta.unknown_color == (255, 0, 0)
    assert meta.evaluator_type == "hyp2former_panoptic"
    recs = DatasetCatalog.get(f"{TINY_PREFIX}_val_open")
    assert any(s["category_id"] == k + 1 and s["isthing"] for r in recs for s in r["segments_info"])


def test_mapper_masks_match_the_png(tiny_root):
    cfg = tiny_cfg()
    mapper = PanopticDatasetMapper(cfg, is_train=True)
    mapper.augmentations.augs = []  # identity, to compare pixel by pixel
    rec = DatasetCatalog.get(f"{TINY_PREFIX}_train")[0]
    out = mapper(rec)
    ids = read_id_png(rec["pan_seg_file_name"])
    inst = out["instances"]
    assert out["image"].shape == (3, 64, 64) and out["image"].dtype == torch.uint8
    for cls, mask, seg in zip(inst.gt_classes, inst.gt_masks.tensor, rec["segments_info"]):
        assert int(cls) == seg["category_id"]
        assert torch.equal(mask, torch.from_numpy(ids == seg["id"]))


def _coco_sample_meta():
    cats = json.loads((COCO_CATEGORIES).read_text())
    return panoptic_metadata(cats)


def test_real_coco_sample_through_registration_and_mapper():
    name = "test_coco_sample_val"
    if name not in DatasetCatalog.list():
        register_panoptic_dataset(
            name, _coco_sample_meta(), COCO_SAMPLE / "val2017", COCO_SAMPLE / "panoptic_val2017",
            COCO_SAMPLE / "annotations" / "panoptic_val2017.json",
        )
    recs = DatasetCatalog.get(name)
    assert [r["image_id"] for r in recs] == [142238, 439180]
    cfg = tiny_cfg(["INPUT.FORMAT", "RGB", "INPUT.IMAGE_SIZE", "256"])
    mapper = PanopticDatasetMapper(cfg, is_train=True)
    mapper.augmentations.augs = []
    out = mapper(recs[1])
    ids = read_id_png(recs[1]["pan_seg_file_name"])
    non_crowd = [s for s in recs[1]["segments_info"] if not s["iscrowd"]]
    assert out["image"].shape == (3, 360, 640)
    assert len(out["instances"]) == len(non_crowd) == 32 - sum(s["iscrowd"] for s in recs[1]["segments_info"])
    first = non_crowd[0]
    assert int(out["instances"].gt_masks.tensor[0].sum()) == int((ids == first["id"]).sum())
    # Contiguous ids: person is COCO id 1 -> 0.
    assert out["instances"].gt_classes[0] == 0
    test_mapper = PanopticDatasetMapper(cfg, is_train=False)
    assert "instances" not in test_mapper(recs[0])


def test_missing_dataset_names_path_and_variable(tmp_path):
    name = "test_missing_dataset"
    register_panoptic_dataset(
        name, _coco_sample_meta(), files=DatasetFiles(tmp_path / "nowhere" / "val2017", tmp_path / "nowhere" / "pan",
                                                      tmp_path / "nowhere" / "x.json", layout="  coco/val2017/*.jpg"),
    )
    with pytest.raises(DatasetMissingError) as e:
        DatasetCatalog.get(name)
    msg = str(e.value)
    assert str(tmp_path / "nowhere" / "val2017") in msg and "DETECTRON2_DATASETS" in msg
    assert "coco/val2017" in msg


def test_undecodable_image_names_the_file(tiny_root, tmp_path):
    rec = dict(DatasetCatalog.get(f"{TINY_PREFIX}_train")[0])
    bad = tmp_path / "broken.png"
    bad.write_bytes(b"not an image at all")
    rec["file_name"] = str(bad)
    mapper = PanopticDatasetMapper(tiny_cfg(), is_train=True)
    with pytest.raises(ImageDecodeError, match="broken.png"):
        mapper(rec)
    bad_pan = dict(rec, file_name=DatasetCatalog.get(f"{TINY_PREFIX}_train")[0]["file_name"])
    shutil.copy(bad, tmp_path / "pan.png")
    bad_pan["pan_seg_file_name"] = str(tmp_path / "pan.png")
    with pytest.raises(ImageDecodeError, match="pan.png"):
        mapper(bad_pan)
    good = DatasetCatalog.get(f"{TINY_PREFIX}_train")[0]["pan_seg_file_name"]
    assert read_id_png(good).shape == (64, 64)


def test_cityscapes_style_multiscale_crop_keeps_masks_aligned(tiny_root):
    cfg = tiny_cfg(["INPUT.AUGMENTATION", "multiscale_crop", "INPUT.MIN_SIZE_TRAIN", "(64, 96)",
                    "INPUT.MAX_SIZE_TRAIN", "200", "INPUT.CROP.TYPE", "absolute", "INPUT.CROP.SIZE", "(40, 56)",
                    "INPUT.COLOR_AUG_SSD", "True"])
    mapper = PanopticDatasetMapper(cfg, is_train=True)
    rec = DatasetCatalog.get(f"{TINY_PREFIX}_train")[1]
    for _ in range(3):
        out = mapper(rec)
        assert out["image"].shape[1:] == (40, 56)
        masks = out["instances"].gt_masks.tensor
        assert masks.shape[1:] == (40, 56) and masks.flatten(1).any(1).all()
        assert not (masks.sum(0) > 1).any()  # segments never overlap


def test_unknown_augmentation_name_is_rejected():
    with pytest.raises(ValueError, match="INPUT.AUGMENTATION"):
        PanopticDatasetMapper(tiny_cfg(["INPUT.AUGMENTATION", "mosaic"]), is_train=True)


def test_the_registration_names_the_file_its_categories_come_from(tmp_path):
    """Without ``categories`` the dataset's own JSON gives them: an error names it as that, not
    as "the categories file"."""
    from hyp2former.data import OpenWorldSpecError, register_openworld_panoptic

    js = tmp_path / "anns.json"
    js.write_text(json.dumps({"images": [], "annotations": []}))
    with pytest.raises(OpenWorldSpecError) as e:
        register_openworld_panoptic("test_no_categories", tmp_path, tmp_path, js, hierarchy="shapes_ow.yaml")
    assert "its panoptic JSON (no categories given)" in str(e.value) and "categories file" not in str(e.value)


def test_a_description_with_a_wrong_root_names_root_and_the_file(tmp_path):
    from hyp2former.data import DatasetDescriptionError, register_datasets_from_file

    desc = tmp_path / "datasets.yaml"
    desc.write_text("root: nowhere\nhierarchy: shapes_ow.yaml\n"
                    "datasets:\n  test_wrong_root: {images: i, panoptic: p, json: a.json}\n")
    with pytest.raises(DatasetDescriptionError) as e:
        register_datasets_from_file(desc)
    msg = str(e.value)
    assert "'root:'" in msg and str(tmp_path / "nowhere") in msg and str(desc) in msg
