"""What a user runs gives what the project measured: the zoo models through detectron2's own
APIs (``zoo://`` paths, ``DefaultPredictor``, ``tools/train_net.py --eval-only``) on the first 32
images of ``val_closed``, against the regression reports stored beside the weights, and the
README's zoo table against the zoo's stored results."""

from __future__ import annotations

import json
import re
import subprocess
import sys

import cv2
import pytest
import torch
from detectron2.checkpoint import DetectionCheckpointer
from detectron2.config import get_cfg
from detectron2.data import DatasetCatalog, MetadataCatalog
from detectron2.engine import DefaultPredictor
from detectron2.modeling import build_model
from detectron2.utils.file_io import PathManager

from conftest import REPO
from hyp2former import add_hyp2former_config, model_zoo
from hyp2former.evaluation.export import contiguous_to_dataset
from hyp2former.model_zoo.regression import open_world_gt, stored_reports, subset_dataset
from hyp2former.model_zoo.zoo import train_info
from hyp2former_eval.score import evaluate_files
from hyp2former_runtime.panoptic_codec import id2rgb

MODELS = model_zoo.list_models()
SPLIT = "val_closed"
# PQ points between a documented path and the stored report. The stored reports come from a
# process on the machine's default thread count; these tests run on one thread (conftest), and a
# different thread count sums convolutions in another order, which can flip a pixel whose mask
# logit sits at the threshold (seen: 1.8e-5 on one model). A wrong setting moves PQ by points
# (the negative controls below).
SAME = 1e-3


def test_zoo_paths_resolve_through_detectron2s_path_manager(tmp_path):
    name = "shapes_ow/hyp2former_mnv2"
    weights = model_zoo.get_checkpoint_path(name)
    assert PathManager.get_local_path(model_zoo.get_checkpoint_url(name)) == str(weights)
    assert PathManager.isfile(f"zoo://{name}/config.yaml") and not PathManager.exists("zoo://no/such_model")
    with pytest.raises(FileNotFoundError, match="available"):
        PathManager.get_local_path("zoo://no/such_model")
    with pytest.raises(PermissionError):
        PathManager.open(f"zoo://{name}/config.yaml", "w")
    # detectron2's own config loading and checkpointer, with only add_hyp2former_config.
    cfg = add_hyp2former_config(get_cfg())
    cfg.merge_from_file(f"zoo://{name}/config.yaml")
    assert cfg.MODEL.WEIGHTS == f"zoo://{name}"
    assert cfg.MODEL.MASK_FORMER.TEST.OBJECT_MASK_THRESHOLD == model_zoo.get_config(name).MODEL.MASK_FORMER.TEST.\
        OBJECT_MASK_THRESHOLD
    model = build_model(cfg)
    DetectionCheckpointer(model).load(cfg.MODEL.WEIGHTS)
    ref = model_zoo.get(name)
    for (k, a), (_, b) in zip(model.state_dict().items(), ref.state_dict().items()):
        assert torch.equal(a, b), k
    # Negative control: a model that loaded nothing differs from the zoo weights.
    fresh = build_model(cfg).state_dict()
    assert not all(torch.equal(fresh[k], v) for k, v in ref.state_dict().items() if v.is_floating_point())


@pytest.mark.parametrize("name", MODELS)
def test_zoo_config_carries_the_settings_chosen_on_val_open_tune(name):
    cfg = model_zoo.get_config(name)
    settings = train_info(name)["inference_settings"]
    for key, s in settings.items():
        node = cfg
        for part in key.split("."):
            node = node[part]
        assert node == s["value"], key
        if s["source"].endswith(".json"):
            record = json.loads((REPO / s["source"]).read_text())
            assert record["dataset"] == "shapes_ow_val_open_tune"
            assert s["value"] in record["chosen"].values()
    assert cfg.MODEL.MASK_FORMER.TEST.OBJECT_MASK_THRESHOLD < 0.8  # not Mask2Former's default
    header = (model_zoo.zoo._folder(name) / "config.yaml").read_text().splitlines()[:6]
    assert any("val_open_tune" in line for line in header)


def _score_predictor(predictor, ds: str, out_dir, open_world: bool) -> dict:
    """Run ``predictor`` (detectron2's ``DefaultPredictor``) on ``ds`` and score it with the
    standalone evaluator."""
    meta = MetadataCatalog.get(ds)
    to_dataset = contiguous_to_dataset(meta)
    png_dir = out_dir / "panoptic"
    png_dir.mkdir(parents=True)
    annotations = []
    for rec in DatasetCatalog.get(ds):
        pan, infos = predictor(cv2.imread(rec["file_name"]))["panoptic_seg"]  # BGR, as DefaultPredictor takes
        stem = rec["file_name"].rsplit("/", 1)[-1].rsplit(".", 1)[0]
        cv2.imwrite(str(png_dir / f"{stem}.png"), id2rgb(pan.cpu().numpy())[..., ::-1])
        annotations.append({"image_id": rec["image_id"], "file_name": f"{stem}.png", "segments_info": [
            {"id": s["id"], "category_id": to_dataset[s["category_id"]]} for s in infos]})
    (out_dir / "predictions.json").write_text(json.dumps({"annotations": annotations}))
    gt = open_world_gt(meta, out_dir / "gt.json") if open_world else meta.panoptic_json
    return evaluate_files(gt, meta.panoptic_root, out_dir / "predictions.json", png_dir,
                          unknown="unknown" if open_world else None, workers=0)["percent"]


@pytest.mark.parametrize("name", MODELS)
def test_default_predictor_gives_the_stored_numbers(tmp_path, name):
    cfg = model_zoo.get_config(name)
    mode = cfg.MODEL.HYP2FORMER.MINING.MODE
    stored = stored_reports(name)["reports"][f"{SPLIT}/{mode}"]["percent"]
    got = _score_predictor(DefaultPredictor(cfg), subset_dataset(SPLIT), tmp_path / "as_shipped", mode != "closed")
    for key in ("PQ_known", "PQ_known_th", "PQ_known_st"):
        assert got[key] == pytest.approx(stored[key], abs=SAME), key
    # Negative control: with Mask2Former's default threshold instead of the shipped one the same
    # comparison fails (the test sees a config that does not carry its settings).
    cfg.defrost()
    cfg.MODEL.MASK_FORMER.TEST.OBJECT_MASK_THRESHOLD = 0.8
    other = _score_predictor(DefaultPredictor(cfg), subset_dataset(SPLIT), tmp_path / "at_0.8", mode != "closed")
    assert any(abs(other[key] - stored[key]) > 100 * SAME for key in ("PQ_known", "PQ_known_th", "PQ_known_st"))


@pytest.mark.parametrize("name", MODELS)
def test_readme_eval_command_gives_the_stored_numbers(tmp_path, name):
    """``tools/train_net.py --config-file zoo://NAME --eval-only``, as the README writes it, on the
    first 32 images of val_closed."""
    cmd = [sys.executable, "tools/train_net.py", "--config-file", f"zoo://{name}", "--eval-only",
           "DATASETS.TEST", f'("{subset_dataset(SPLIT)}",)', "OUTPUT_DIR", str(tmp_path)]
    readme = (REPO / "README.md").read_text()
    assert "tools/train_net.py --config-file zoo://" in readme and "--eval-only" in readme
    r = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "FutureWarning" not in r.stderr and "No CUDA runtime" not in r.stderr
    got = json.loads((tmp_path / "eval_metrics.json").read_text())["panoptic_seg"]
    mode = model_zoo.get_config(name).MODEL.HYP2FORMER.MINING.MODE
    stored = stored_reports(name)["reports"][f"{SPLIT}/{mode}"]["percent"]
    assert got["PQ"] == pytest.approx(stored["PQ_known"], abs=SAME)
    assert got["PQ_th"] == pytest.approx(stored["PQ_known_th"], abs=SAME)


def _readme_zoo_rows() -> dict[str, list[str]]:
    text = (REPO / "README.md").read_text()
    rows = {}
    for line in text.splitlines():
        m = re.match(r"\|\s*`(shapes_ow/[a-z0-9_]+)`\s*\|(.*)\|\s*$", line)
        if m:
            rows[m.group(1)] = [c.strip() for c in m.group(2).split("|")]
    return rows


def test_readme_zoo_table_equals_the_stored_results():
    """The README's zoo table: mining as shipped, threshold, then PQ / PQ_th / PQ_st on val_closed
    in closed mode, known PQ on val_closed as shipped, unknown PQ on val_open as shipped."""
    rows = _readme_zoo_rows()
    assert set(rows) == set(MODELS)
    for name, cells in rows.items():
        cfg = model_zoo.get_config(name)
        mode = cfg.MODEL.HYP2FORMER.MINING.MODE
        res = json.loads((model_zoo.zoo._folder(name) / "results.json").read_text())["reports"]
        closed, shipped, opened = (res["val_closed/closed"]["percent"], res[f"val_closed/{mode}"]["percent"],
                                   res[f"val_open/{mode}"]["percent"])
        want = [f"{closed['PQ_known']:.1f}", f"{closed['PQ_known_th']:.1f}", f"{closed['PQ_known_st']:.1f}",
                f"{shipped['PQ_known']:.1f}", f"{opened['PQ_unk']:.1f}"]
        assert cells[0].strip("`") == mode and float(cells[1]) == cfg.MODEL.MASK_FORMER.TEST.OBJECT_MASK_THRESHOLD
        assert cells[2:7] == want, (name, cells, want)


def test_tools_demo_gives_the_stored_numbers(tmp_path):
    """``tools/demo.py --config-file zoo://NAME`` on the first 32 images of val_closed: its
    panoptic PNGs and segments, scored by the standalone evaluator, give the stored report."""
    name = "shapes_ow/hyp2former_mnv2"
    ds = subset_dataset(SPLIT)
    recs = DatasetCatalog.get(ds)
    inp = tmp_path / "in"
    inp.mkdir()
    for rec in recs:
        (inp / rec["file_name"].rsplit("/", 1)[-1]).symlink_to(rec["file_name"])
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "tools/demo.py", "--config-file", f"zoo://{name}", "--input", str(inp),
                        "--output", str(out)], cwd=REPO, capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    meta = MetadataCatalog.get(ds)
    to_dataset = contiguous_to_dataset(meta)
    annotations = []
    for rec in recs:
        stem = rec["file_name"].rsplit("/", 1)[-1].rsplit(".", 1)[0]
        segs = json.loads((out / f"{stem}_segments.json").read_text())["segments"]
        annotations.append({"image_id": rec["image_id"], "file_name": f"{stem}_panoptic.png", "segments_info": [
            {"id": s["id"], "category_id": to_dataset[s["category_id"]]} for s in segs]})
    (tmp_path / "pred.json").write_text(json.dumps({"annotations": annotations}))
    mode = model_zoo.get_config(name).MODEL.HYP2FORMER.MINING.MODE
    got = evaluate_files(open_world_gt(meta, tmp_path / "gt.json"), meta.panoptic_root, tmp_path / "pred.json",
                         out, unknown="unknown", workers=0)["percent"]
    stored = stored_reports(name)["reports"][f"{SPLIT}/{mode}"]["percent"]
    for key in ("PQ_known", "PQ_known_th", "PQ_known_st"):
        assert got[key] == pytest.approx(stored[key], abs=SAME), key
