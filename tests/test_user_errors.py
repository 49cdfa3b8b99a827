"""What a new user meets: bad input named at the first point it can be seen, shown by the tools as
one line without a traceback (``--debug`` shows it), unknowns marked in every output, and a
closed-mode evaluation that says so instead of printing unknown PQ of 0.0."""

from __future__ import annotations

import json
import logging
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from detectron2.data import DatasetCatalog
from PIL import Image

from conftest import REPO, TINY_PREFIX, tiny_cfg, tiny_opts
from hyp2former.data import register_panoptic_dataset
from hyp2former.data.core.catalog_check import DatasetNotRegisteredError, MetadataMissingError, require_registered
from hyp2former.data.dataset_mappers.dataset_mapper import PanopticDatasetMapper, PanopticSizeError
from hyp2former.evaluation.open_set_panoptic import OpenSetPanopticEvaluator
from hyp2former.modeling.postprocess import ImageMasks, PostProcessor
from hyp2former_data.panoptic_files import DatasetMissingError
from hyp2former_eval.user_errors import UserInputError, run_tool
from hyp2former_runtime.predict_cli import draw


def _tool(*args: str, env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *args], cwd=REPO, capture_output=True, text=True, timeout=600, env=env)


# --------------------------------------------------------------------------- one line, no traceback


def test_run_tool_shows_a_user_error_as_one_line_and_a_bug_with_its_traceback(capsys):
    def bad_input():
        raise DatasetMissingError("dataset 'x': image folder not found at '/nowhere'")

    assert run_tool(bad_input, debug=False) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: dataset 'x': image folder not found") and err.count("\n") == 1
    with pytest.raises(DatasetMissingError):
        run_tool(bad_input, debug=True)
    with pytest.raises(ZeroDivisionError):  # a programming error keeps its traceback
        run_tool(lambda: 1 / 0, debug=False)


def test_an_error_from_a_data_loader_worker_shows_its_own_message(capsys):
    class Wrapped(UserInputError, ValueError):
        pass

    def worker_error():  # how torch's DataLoader re-raises a worker's exception in the main process
        raise Wrapped("Caught Wrapped in DataLoader worker process 0.\nOriginal Traceback (most recent call last):\n"
                      '  File "x.py", line 1, in f\nWrapped: the panoptic PNG a.png is 3x4 but its image b.jpg is 5x6')

    assert run_tool(worker_error, debug=False) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: the panoptic PNG a.png is 3x4") and err.count("\n") == 1


def test_train_net_names_an_unregistered_dataset_and_the_closest_ones():
    r = _tool("tools/train_net.py", "--config-file", "configs/shapes_ow/hyp2former_mnv2.yaml",
              "DATASETS.TRAIN", '("shapes_ow_trian",)')
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1, r.stderr[-3000:]
    assert "dataset 'shapes_ow_trian' is not registered" in lines[0] and "shapes_ow_train" in lines[0]
    assert "Traceback" not in r.stderr
    dbg = _tool("tools/train_net.py", "--config-file", "configs/shapes_ow/hyp2former_mnv2.yaml", "--debug",
                "DATASETS.TRAIN", '("shapes_ow_trian",)')
    assert dbg.returncode != 0 and "Traceback" in dbg.stderr and "DatasetNotRegisteredError" in dbg.stderr


def test_a_value_of_the_wrong_type_is_one_line_naming_the_overrides():
    r = _tool("tools/demo.py", "--config-file", "configs/shapes_ow/hyp2former_mnv2.yaml", "--input", "README.md",
              "--output", "/tmp/unused", "--opts", "MODEL.HYP2FORMER.CURVATURE", "-1")
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr[-2000:]
    assert "MODEL.HYP2FORMER.CURVATURE" in r.stderr and "command-line overrides" in r.stderr


def test_require_registered_suggests_close_names():
    with pytest.raises(DatasetNotRegisteredError, match="closest registered names: shapes_ow_val_open"):
        require_registered("shapes_ow_val_opne")
    require_registered("shapes_ow_val_open")


def test_a_dataset_without_known_classes_names_the_call_that_sets_them(tiny_root):
    name = "test_no_known_classes"
    if name not in DatasetCatalog.list():
        DatasetCatalog.register(name, lambda: [])
    cfg = tiny_cfg()
    cfg.defrost()
    cfg.DATASETS.TRAIN = (name,)
    cfg.MODEL.HYP2FORMER.HYPERBOLIC_ON = True
    from detectron2.modeling import build_model

    with pytest.raises(MetadataMissingError, match="register_openworld_panoptic"):
        build_model(cfg)


# --------------------------------------------------------------------------- sizes and paths


def test_the_mapper_names_a_panoptic_png_of_another_size(tiny_root, tmp_path):
    rec = dict(DatasetCatalog.get(f"{TINY_PREFIX}_train")[0])
    small = tmp_path / "small.png"
    Image.open(rec["pan_seg_file_name"]).resize((32, 40)).save(small)
    rec["pan_seg_file_name"] = str(small)
    with pytest.raises(PanopticSizeError) as e:
        PanopticDatasetMapper(tiny_cfg(), is_train=True)(rec)
    assert "small.png is 32x40" in str(e.value) and Path(rec["file_name"]).name in str(e.value)


def test_the_evaluator_names_the_image_whose_png_has_another_size(tiny_root):
    ev = OpenSetPanopticEvaluator(f"{TINY_PREFIX}_val_closed")
    ev.reset()
    rec = DatasetCatalog.get(f"{TINY_PREFIX}_val_closed")[0]
    wrong = torch.zeros((rec["height"] + 3, rec["width"]), dtype=torch.int32)
    with pytest.raises(UserInputError) as e:
        ev.process([{"image_id": rec["image_id"], "file_name": rec["file_name"]}], [{"panoptic_seg": (wrong, [])}])
    assert Path(rec["file_name"]).name in str(e.value) and f"image {rec['image_id']}" in str(e.value)


@pytest.mark.parametrize("relative", [False, True])
def test_the_missing_dataset_message_gives_the_advice_for_its_path(tmp_path, monkeypatch, relative):
    monkeypatch.chdir(tmp_path)
    name = f"test_missing_{'rel' if relative else 'abs'}"
    base = Path("nowhere") if relative else tmp_path / "nowhere"
    meta = {"thing_dataset_id_to_contiguous_id": {}, "stuff_dataset_id_to_contiguous_id": {}}
    if name not in DatasetCatalog.list():
        register_panoptic_dataset(name, meta, base / "img", base / "pan", base / "x.json")
    with pytest.raises(DatasetMissingError) as e:
        DatasetCatalog.get(name)
    msg = str(e.value)
    assert "Expected layout" not in msg  # no layout registered: none printed
    if relative:
        assert "is relative" in msg and str(tmp_path) in msg
    else:
        assert "absolute path outside $DETECTRON2_DATASETS" in msg and "does not move it" in msg


# --------------------------------------------------------------------------- unknowns marked


def test_model_segments_carry_the_unknown_flag():
    from hyp2former.modeling.postprocess import QuerySelection

    inf = PostProcessor(num_classes=3, thing_ids=[0, 1], object_mask_threshold=0.0, overlap_threshold=0.0,
                        unknown_id=4)
    masks = torch.full((2, 8, 8), -10.0)
    masks[0, :, :4] = 10.0
    masks[1, :, 4:] = 10.0
    logits = torch.full((2, 4), -10.0)  # K = 3 known classes + no-object
    logits[0, 0] = 10.0
    known = inf.select_known(logits)
    known = QuerySelection(known.keep & torch.tensor([True, False]), known.labels, known.scores)
    extra = QuerySelection(torch.tensor([False, True]), torch.tensor([4, 4]), torch.tensor([0.0, 0.9]))
    _, segs = inf.panoptic(ImageMasks.at_output_resolution(masks), known, extra)
    assert {s["category_id"]: s["unknown"] for s in segs} == {0: False, 4: True}
    closed_pp = PostProcessor(num_classes=3, thing_ids=[0, 1], object_mask_threshold=0.0, overlap_threshold=0.0)
    _, closed = closed_pp.panoptic(ImageMasks.at_output_resolution(masks), closed_pp.select_known(logits), None)
    assert closed and all("unknown" not in s for s in closed)  # no unknown class: detectron2's fields only


def test_runtime_predictions_mark_unknowns_and_draw_labels(tmp_path):
    from hyp2former_runtime.predictions import PredictionWriter

    pan = np.zeros((40, 60), np.int32)
    pan[:, :30], pan[:, 30:] = 1, 2
    segs = [{"id": 1, "category_id": 0, "score": 0.9, "unknown": False, "name": "apple"},
            {"id": 2, "category_id": 5, "score": 0.8, "unknown": True, "name": "unknown"}]
    w = PredictionWriter(tmp_path, {0: 1, 5: 201})
    w.add(7, "x.png", pan, segs)
    ann = json.loads(w.write().read_text())["annotations"][0]["segments_info"]
    assert ann[1]["unknown"] is True and "unknown" not in ann[0]
    image = np.full((40, 60, 3), 90, np.uint8)
    result = {"panoptic_seg": pan, "segments_info": segs}
    labelled = draw(image, result, {0: (0, 200, 0), 5: (200, 0, 0)})
    unlabelled = draw(image, {"panoptic_seg": pan, "segments_info": [dict(s, name="") for s in segs]},
                      {0: (0, 200, 0), 5: (200, 0, 0)})
    assert (labelled != unlabelled).any(axis=2).sum() > 20  # the names are drawn


# --------------------------------------------------------------------------- closed mode says so


class _Keep(logging.Handler):
    """Collects the messages of the ``hyp2former`` logger itself (detectron2's ``setup_logger``,
    run by earlier tests, stops them from reaching pytest's root handler)."""

    def __init__(self) -> None:
        super().__init__(logging.INFO)
        self.messages: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.messages.append(record.getMessage())


def _kept(fn) -> list[str]:
    log = logging.getLogger("hyp2former")
    keep, level = _Keep(), log.level
    log.addHandler(keep)
    log.setLevel(logging.INFO)
    try:
        fn()
    finally:
        log.removeHandler(keep)
        log.setLevel(level)
    return keep.messages


def test_a_closed_mode_evaluation_says_so_instead_of_unknown_zeros(tiny_root):
    from detectron2.utils.logger import setup_logger

    setup_logger(name="hyp2former", abbrev_name="h2f")  # as train_net does: no propagation to the root
    ev = OpenSetPanopticEvaluator(f"{TINY_PREFIX}_val_open", mining_mode="closed")
    ev.reset()
    for rec in DatasetCatalog.get(f"{TINY_PREFIX}_val_open")[:2]:
        ev.process([{"image_id": rec["image_id"]}], [{"panoptic_seg": (torch.zeros((rec["height"], rec["width"]),
                                                                                   dtype=torch.int32), [])}])
    text = "\n".join(_kept(ev.evaluate))
    assert "closed mode: no unknowns predicted" in text and "| Unknown " not in text


def test_a_split_without_ground_truth_unknowns_prints_no_unknown_row(tiny_root):
    """val_closed has no GT unknowns: an open-world evaluation on it says so instead of an
    ``Unknown 0.000`` row that reads like a measured zero (the results keep their keys)."""
    from detectron2.utils.logger import setup_logger

    setup_logger(name="hyp2former", abbrev_name="h2f")
    DatasetCatalog.get(f"{TINY_PREFIX}_val_closed")  # generated on first use
    ev = OpenSetPanopticEvaluator(f"{TINY_PREFIX}_val_closed", mining_mode="hierarchy")
    ev.reset()
    for rec in DatasetCatalog.get(f"{TINY_PREFIX}_val_closed")[:2]:
        ev.process([{"image_id": rec["image_id"]}], [{"panoptic_seg": (torch.zeros((rec["height"], rec["width"]),
                                                                                   dtype=torch.int32), [])}])
    res = {}
    text = "\n".join(_kept(lambda: res.update(ev.evaluate())))
    assert "has no ground-truth unknowns" in text and "| Unknown " not in text and "| Known " in text
    assert "PQ_unk" in res["panoptic_seg"]


def test_the_readme_training_command_ends_with_the_closed_mode_line(tiny_root, tmp_path):
    """The README's training command (configs/shapes_ow/hyp2former_mnv2.yaml) evaluates its own
    TEST split in its own mining mode at the end: the same evaluation here, on the tiny copy."""
    readme = (REPO / "README.md").read_text()
    assert "python tools/train_net.py --config-file configs/shapes_ow/hyp2former_mnv2.yaml" in readme
    from hyp2former.engine.train_cli import main, parse_args

    args = parse_args(["--config-file", "configs/shapes_ow/hyp2former_mnv2.yaml", "--eval-only",
                       *tiny_opts(str(tmp_path)), "MODEL.WEIGHTS", ""])
    assert any("closed mode: no unknowns predicted" in m for m in _kept(lambda: main(args)))


# --------------------------------------------------------------------------- every record, before training


def _tiny_copy(tmp_path: Path, split: str, name: str, edit) -> Path:
    """Register ``name``: the tiny ``split`` with its PNG folder copied and ``edit(data, png_dir)``
    applied to its JSON (returned rewritten) and PNGs."""
    import shutil

    from detectron2.data import MetadataCatalog

    from hyp2former.data.datasets.shapes_ow.register import shapes_ow_metadata

    DatasetCatalog.get(f"{TINY_PREFIX}_{split}")  # generated on first use
    meta = MetadataCatalog.get(f"{TINY_PREFIX}_{split}")
    pngs = tmp_path / f"{name}_png"
    shutil.copytree(meta.panoptic_root, pngs)
    data = json.loads(Path(meta.panoptic_json).read_text())
    edit(data, pngs)
    js = tmp_path / f"{name}.json"
    js.write_text(json.dumps(data))
    if name in DatasetCatalog.list():
        DatasetCatalog.remove(name)
        MetadataCatalog.remove(name)
    register_panoptic_dataset(name, shapes_ow_metadata(), meta.image_root, pngs, js)
    return js


def test_the_check_reads_the_last_record_and_names_each_defect(tiny_root, tmp_path, capsys):
    from hyp2former_data.check import check_dataset
    from hyp2former_data.check_cli import main as check_main

    def plant(data: dict, pngs: Path) -> None:
        last = data["annotations"][-1]
        png = pngs / last["file_name"]
        Image.open(png).resize((20, 24), Image.NEAREST).save(png)  # a wrong-size PNG in the last record
        first = data["annotations"][0]
        first["segments_info"].append({**first["segments_info"][0], "id": 77777})  # listed, no pixel
        data["annotations"][1]["segments_info"][0]["area"] += 5  # an area that is not its pixel count

    plant_name = f"{TINY_PREFIX}_planted_val_closed"
    _tiny_copy(tmp_path, "val_closed", plant_name, plant)
    problems, _ = check_dataset(plant_name)
    text = "\n".join(problems)
    last = json.loads((tmp_path / f"{plant_name}.json").read_text())["annotations"][-1]["file_name"]
    assert len(problems) == 3, text
    assert f"{last} is 20x24" in text and "write the PNG again at its image's size" in text
    assert "segment(s) [77777]" in text and "has area" in text and "pixels in the PNG" in text
    capsys.readouterr()
    assert check_main([plant_name]) == 2
    err = capsys.readouterr().err
    assert len([ln for ln in err.splitlines() if ln.startswith("error:")]) == 3
    clean, notes = check_dataset(f"{TINY_PREFIX}_val_closed")
    assert clean == [] and "every record read" in notes[-1]


def test_a_category_the_categories_lack_is_one_line_before_the_first_iteration(tiny_root, tmp_path, capsys):
    from hyp2former.engine.train_cli import main as train_main

    def plant(data: dict, pngs: Path) -> None:
        data["annotations"][-1]["segments_info"][0]["category_id"] = 999

    name = f"{TINY_PREFIX}_badcat_train"
    _tiny_copy(tmp_path, "train", name, plant)
    out = tmp_path / "run"
    capsys.readouterr()
    rc = train_main(["--config-file", "configs/shapes_ow/hyp2former_mnv2.yaml", *tiny_opts(str(out)),
                     "DATASETS.TRAIN", f'("{name}",)', "DATASETS.TEST", "()"])
    # (handlers earlier tests left on closed streams may add "--- Logging error ---" blocks: not ours)
    cap = capsys.readouterr()
    err = [ln for ln in cap.err.splitlines() if ln.startswith("error:")]
    assert rc == 2 and len(err) == 1, cap.err[-3000:]
    assert "category 999" in err[0] and name in err[0] and "KeyError" not in cap.out + cap.err
    assert not (out / "metrics.json").exists()  # stopped before the first iteration


def test_a_wrong_size_png_met_in_training_is_one_line_without_detectron2s_traceback(tiny_root, tmp_path, capsys):
    from hyp2former.engine.train_cli import main as train_main

    def plant(data: dict, pngs: Path) -> None:
        for ann in data["annotations"]:  # every record: the first batch meets one
            png = pngs / ann["file_name"]
            Image.open(png).resize((20, 24), Image.NEAREST).save(png)

    name = f"{TINY_PREFIX}_badsize_train"
    _tiny_copy(tmp_path, "train", name, plant)
    capsys.readouterr()
    rc = train_main(["--config-file", "configs/shapes_ow/hyp2former_mnv2.yaml", *tiny_opts(str(tmp_path / "run")),
                     "DATASETS.TRAIN", f'("{name}",)', "DATASETS.TEST", "()"])
    cap = capsys.readouterr()
    err = [ln for ln in cap.err.splitlines() if ln.startswith("error:")]  # (see the test above on other lines)
    assert rc == 2 and len(err) == 1 and "is 20x24" in err[0], cap.err[-3000:]
    assert "Exception during training" not in cap.out + cap.err  # detectron2's record of the traceback
