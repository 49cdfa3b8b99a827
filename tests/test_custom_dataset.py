"""A user's own dataset: docs/CUSTOM_DATASET.md run command by command on a generated dataset that
is not shapes_ow (``tests/custom_dataset.py``), the split and hierarchy tools, the one registration
call and its description files, the bad inputs each of them must name in one line, and EOPSN's
COCO protocols."""

from __future__ import annotations

import hashlib
import importlib.util
import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from custom_dataset import PRESPLIT_UNKNOWN_ID, UNKNOWN, build_fruitstand, build_presplit
from detectron2.data import DatasetCatalog, MetadataCatalog
from replicas import build_coco

import hyp2former
from hyp2former.data import (
    OpenWorldSpecError,
    load_panoptic_json,
    register_datasets_from_file,
    register_openworld_panoptic,
)
from hyp2former.data.core.description import DatasetDescriptionError
from hyp2former.data.dataset_mappers.dataset_mapper import PanopticDatasetMapper
from hyp2former.evaluation.open_set_panoptic import eopsn_table
from hyp2former.experiments.tuning import check_split
from hyp2former.hyperbolic.hierarchy import HierarchyError
from hyp2former_data.coco import EOPSN_KS, coco_categories, coco_openworld_unknown
from hyp2former_data.openworld_split import _tune_share, least_frequent, split_train, split_val

REPO = Path(__file__).resolve().parent.parent
DOC = REPO / "docs" / "CUSTOM_DATASET.md"


def _tool(name: str):
    spec = importlib.util.spec_from_file_location(name, REPO / "tools" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def blocks(lang: str) -> list[str]:
    return re.findall(rf"^```{lang}\n(.*?)^```", DOC.read_text(), flags=re.S | re.M)


@pytest.fixture(scope="module")
def fruit_root(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("fruit_data")
    build_fruitstand(root)
    build_presplit(root)  # section 10's `stall`, already split
    return root


# ------------------------------------------------------------------------------- the document


@pytest.fixture(scope="module")
def followed(fruit_root, tmp_path_factory) -> dict:
    """Every ``bash`` block of docs/CUSTOM_DATASET.md, in order, in one shell, from a folder laid
    out as the repository root (its tools and configs) where the user's own files are written;
    one torch thread per command (``make test`` runs files on every core; this model trains as
    fast on one as on two)."""
    work = tmp_path_factory.mktemp("user_project")
    for part in ("tools", "configs"):
        (work / part).symlink_to(REPO / part)
    cmds = blocks("bash")
    assert len(cmds) >= 8, "docs/CUSTOM_DATASET.md lost its commands"
    script = "".join(f"echo '### block {i}' >&2\n{c}" for i, c in enumerate(cmds))
    env = dict(os.environ, DETECTRON2_DATASETS=str(fruit_root), OMP_NUM_THREADS="1",
               PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}")
    res = subprocess.run(["bash", "-euo", "pipefail", "-c", script], cwd=work, env=env, capture_output=True,
                         text=True, timeout=1500)
    (work / "doc_run.log").write_text(res.stdout + res.stderr)
    if res.returncode != 0:
        started = re.findall(r"### block (\d+)", res.stderr)
        failed = cmds[int(started[-1])] if started else "?"
        pytest.fail(f"docs/CUSTOM_DATASET.md: this block failed:\n{failed}\n{res.stderr[-4000:]}")
    return {"work": work, "out": res.stdout, "err": res.stderr, "env": env}


def test_the_document_ends_with_a_model_that_reports_known_and_unknown_pq(followed):
    work = followed["work"]
    metrics = json.loads((work / "output/fruitstand/eval/eval_metrics.json").read_text())
    assert set(metrics) == {"fruitstand_val_closed", "fruitstand_val_open"}
    closed, opened = metrics["fruitstand_val_closed"]["panoptic_seg"], metrics["fruitstand_val_open"]["panoptic_seg"]
    assert all(math.isfinite(closed[k]) for k in ("PQ", "PQ_th", "PQ_st"))
    assert all(math.isfinite(opened[k]) for k in ("PQ", "PQ_unk", f"unknown_recall/{UNKNOWN}"))
    assert closed["PQ_st"] > 50, closed  # the two stuff classes are learnt in the document's schedule
    # The choice was made on the tuning split, with every trial recorded.
    for rec in ("tuning_threshold", "tuning_k"):
        r = json.loads((work / f"output/fruitstand/{rec}.json").read_text())
        assert r["dataset"] == "fruitstand_val_open_tune" and r["trials"] and r["chosen"]
    assert "chosen on fruitstand_val_open_tune: object threshold" in followed["out"]


def test_the_document_draws_exports_and_runs_the_model_outside_detectron2(followed, fruit_root):
    work = followed["work"]
    val_images = sorted((fruit_root / "fruitstand/images/val").glob("*.jpg"))
    assert len(list((work / "output/fruitstand/demo").glob("*_segments.json"))) == len(val_images)
    spec = json.loads((work / "output/fruitstand/export/runtime.json").read_text())
    assert [c["name"] for c in spec["classes"]] == ["apple", "pear", "lemon", "orange", "table", "wall"]
    preds = json.loads((work / "output/fruitstand/runtime/predictions.json").read_text())
    assert len(preds["annotations"]) == len(val_images)
    assert (work / "output/fruitstand/hierarchy.png").stat().st_size > 1000
    h = (work / "fruitstand/fruitstand_h3.yaml").read_text()
    assert "{held_out: plum}" in h and "3 levels (H3)" in followed["out"]


def test_the_documents_already_split_route_names_the_held_out_class(followed, fruit_root):
    work = followed["work"]
    metrics = json.loads((work / "output/stall/eval/eval_metrics.json").read_text())
    assert set(metrics) == {"stall_val_closed", "stall_val_open"}
    opened = metrics["stall_val_open"]["panoptic_seg"]
    assert math.isfinite(opened["PQ_unk"]) and math.isfinite(opened[f"unknown_recall/{UNKNOWN}"])
    assert not any(re.fullmatch(r"unknown_recall/\d+", k) for k in opened)  # by name, not by id
    log = followed["out"] + followed["err"]
    assert re.search(rf"Unknown recall per held-out class: {UNKNOWN} \d", log)
    rec = json.loads((fruit_root / "stall/annotations/stall_tune_split.json").read_text())
    assert rec["held_out_categories"][0]["name"] == UNKNOWN and rec["seed"] == 0 and rec["tune_fraction"] == 0.4
    src = json.loads((fruit_root / "stall/annotations/panoptic_val_open.json").read_text())
    assert rec["images"]["val_open"] + rec["images"]["val_open_tune"] == len(src["images"])
    assert "{held_out: plum}" in (work / "stall/stall_h3.yaml").read_text()
    assert json.loads((work / "output/stall/tuning_threshold.json").read_text())["dataset"] == "stall_val_open_tune"


def test_the_documents_python_block_registers_and_loads(followed):
    (code,) = blocks("python")
    res = subprocess.run([sys.executable, "-c", code], cwd=followed["work"], env=followed["env"], capture_output=True,
                         text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    n_open = len(json.loads((Path(followed["env"]["DETECTRON2_DATASETS"]) /
                             "fruitstand/annotations/fruitstand_val_open.json").read_text())["images"])
    assert res.stdout.startswith(f"{n_open} images; known: ['apple', 'pear', 'lemon', 'orange', 'table', 'wall']")


# ------------------------------------------------------------------------------- the split


def _split_main(*args: str):
    return _tool("make_openworld_split").main(list(args))


def _fruit_jsons(root: Path) -> tuple[Path, Path]:
    ann = root / "fruitstand/annotations"
    return ann / "panoptic_train.json", ann / "panoptic_val.json"


def test_both_training_rules(fruit_root):
    train = json.loads(_fruit_jsons(fruit_root)[0].read_text())
    plum = {c["id"] for c in train["categories"] if c["name"] == UNKNOWN}
    with_plum = {a["image_id"] for a in train["annotations"]
                 if any(s["category_id"] in plum for s in a["segments_info"])}
    assert 0 < len(with_plum) < len(train["images"])
    removed = split_train(train, plum, "remove")
    assert {i["id"] for i in removed["images"]} == {i["id"] for i in train["images"]} - with_plum
    voided = split_train(train, plum, "void")
    assert len(voided["images"]) == len(train["images"])
    assert not any(s["category_id"] in plum for a in voided["annotations"] for s in a["segments_info"])
    # Only the unknown segments went: every other segment of a voided image stays as it was.
    orig = {a["image_id"]: a for a in train["annotations"]}
    for a in voided["annotations"]:
        assert a["segments_info"] == [s for s in orig[a["image_id"]]["segments_info"] if s["category_id"] not in plum]
    assert all(c["name"] != UNKNOWN for c in removed["categories"] + voided["categories"])


def test_validation_parts_and_tuning_share(fruit_root):
    val = json.loads(_fruit_jsons(fruit_root)[1].read_text())
    plum = {c["id"] for c in val["categories"] if c["name"] == UNKNOWN}
    parts = split_val(val, plum, with_all=True, tune_fraction=0.5, seed=3)
    ids = {k: {i["id"] for i in v["images"]} for k, v in parts.items()}
    assert ids["val_open"].isdisjoint(ids["val_open_tune"]) and ids["val_closed"].isdisjoint(ids["val_closed_tune"])
    assert ids["val_open"] | ids["val_open_tune"] | ids["val_closed"] | ids["val_closed_tune"] == {
        i["id"] for i in val["images"]}
    assert ids["val_all"] == ids["val_open"] | ids["val_closed"]
    segs = [s for a in parts["val_open"]["annotations"] for s in a["segments_info"]]
    assert any(s["category_id"] == 201 and s["original_category_id"] in plum for s in segs)
    again = split_val(val, plum, tune_fraction=0.5, seed=3)
    assert again["val_open_tune"] == parts["val_open_tune"]  # seeded, order-free choice


def test_least_frequent_is_the_rarest_thing_classes(fruit_root):
    train = json.loads(_fruit_jsons(fruit_root)[0].read_text())
    counts: dict[int, int] = {}
    for a in train["annotations"]:
        for s in a["segments_info"]:
            counts[s["category_id"]] = counts.get(s["category_id"], 0) + 1
    things = sorted((c for c in train["categories"] if c["isthing"]), key=lambda c: (counts.get(c["id"], 0), c["id"]))
    assert least_frequent(train, 0.2) == [things[0]["name"]]  # 20 % of 5 thing classes
    assert least_frequent(train, 0.4) == [things[0]["name"], things[1]["name"]]


# The COCO split files on the replica (tests/replicas.py build_coco), sha256.
COCO_SPLIT_SHA256 = {
    "panoptic_train2017_openworld.json": "b9b2d0e75179abfd1e085ab687f1af02f583db4250e611d5cc1158fb77a0f920",
    "panoptic_val2017_openworld_closed.json": "6089e7db72102e87f74733745807b0389b48d228d4bc1a46e767225f6a8145dc",
    "panoptic_val2017_openworld_open.json": "4a2896311a031ff8540a8d0cca5d2a4afaf3ceafb7c3c520ebe1af90b04b22b4",
}


def test_the_split_tool_reproduces_the_coco_split_byte_for_byte(tmp_path):
    coco = build_coco(tmp_path)
    ann = coco / "annotations"
    out = tmp_path / "tool"
    names = ["--name", "train=panoptic_train2017_openworld.json",
             "--name", "val_open=panoptic_val2017_openworld_open.json",
             "--name", "val_closed=panoptic_val2017_openworld_closed.json"]
    assert _split_main("--train-json", str(ann / "panoptic_train2017.json"),
                       "--val-json", str(ann / "panoptic_val2017.json"),
                       "--unknown-list", str(REPO / "hyp2former/data/splits/coco_openworld_unknown.txt"),
                       "--description", "COCO 2017 panoptic", "--output", str(out), "--prefix", "coco", *names) == 0
    assert _tool_prepare(coco) == 0
    for name, digest in COCO_SPLIT_SHA256.items():
        assert hashlib.sha256((out / name).read_bytes()).hexdigest() == digest, name
        assert (out / name).read_bytes() == (ann / name).read_bytes(), name
    record = json.loads((out / "coco_split.json").read_text())
    assert record["images"] == {"train": 3, "val_open": 2, "val_closed": 3} and len(record["categories"]) == 133


def _tool_prepare(coco: Path) -> int:
    from hyp2former_data.prepare_coco_cli import main

    return main(["--coco-root", str(coco)])


@pytest.mark.parametrize("args,needle", [
    (["--unknown", "kiwi"], "unknown class 'kiwi' is not a category"),
    (["--unknown", "wall"], "unknown class 'wall' is a stuff category"),
    (["--unknown", "plumm"], "(closest: plum)"),
    (["--least-frequent", "1.5"], "--least-frequent takes a fraction"),
])
def test_bad_split_input_is_one_line(fruit_root, tmp_path, capsys, args, needle):
    train, val = _fruit_jsons(fruit_root)
    rc = _split_main("--train-json", str(train), "--val-json", str(val), *args, "--output", str(tmp_path / "o"))
    err = capsys.readouterr().err
    assert rc == 2 and needle in err and err.count("\n") == 1, err
    assert not (tmp_path / "o").exists()  # nothing written


def test_a_missing_annotation_file_is_one_line(tmp_path, capsys):
    rc = _split_main("--train-json", str(tmp_path / "no.json"), "--val-json", str(tmp_path / "no.json"),
                     "--unknown", "x", "--output", str(tmp_path / "o"))
    err = capsys.readouterr().err
    assert rc == 2 and "no.json does not exist" in err and err.count("\n") == 1


# ------------------------------------------------------------------------------- the hierarchy


def _split_record(fruit_root: Path, tmp_path: Path) -> Path:
    train, val = _fruit_jsons(fruit_root)
    out = tmp_path / "ann"
    assert _split_main("--train-json", str(train), "--val-json", str(val), "--unknown", UNKNOWN, "--tune-fraction",
                       "0.5", "--output", str(out), "--prefix", "fs") == 0
    return out / "fs_split.json"


def test_the_hierarchy_tool_drafts_both_depths(fruit_root, tmp_path, capsys):
    cats = str(_split_record(fruit_root, tmp_path))
    mk = _tool("make_hierarchy").main
    assert mk(["--categories", cats, "--unknown", UNKNOWN, "--output", str(tmp_path / "h4.yaml"),
               "--draw", str(tmp_path / "h4.png")]) == 0
    out = capsys.readouterr().out
    assert "4 levels (H4)" in out and "level 1: inner nodes (centroids): pome, citrus, furniture, building" in out
    assert (tmp_path / "h4.png").stat().st_size > 1000
    assert mk(["--categories", cats, "--unknown", UNKNOWN, "--levels", "3", "--output", str(tmp_path / "h3.yaml")]) == 0
    assert "3 levels (H3)" in capsys.readouterr().out
    assert mk(["--check", str(tmp_path / "h3.yaml"), "--categories", cats, "--unknown", UNKNOWN]) == 0


def test_the_hierarchy_tool_takes_a_parents_tree(fruit_root, tmp_path, capsys):
    cats = str(_split_record(fruit_root, tmp_path))
    tree = tmp_path / "tree.yaml"
    tree.write_text("parents: {fruit: object, apple: fruit, pear: fruit, lemon: fruit, orange: fruit, plum: fruit,\n"
                    "          surface: background, table: surface, wall: surface}\n")
    assert _tool("make_hierarchy").main(["--categories", cats, "--unknown", UNKNOWN, "--tree", str(tree),
                                         "--output", str(tmp_path / "h.yaml")]) == 0
    import yaml

    tree = yaml.safe_load((tmp_path / "h.yaml").read_text())["root"]
    assert tree["object"] == {"fruit": ["apple", "pear", "lemon", "orange", {"held_out": "plum"}]}
    assert tree["background"] == {"surface": ["table", "wall"]} and tree["ignored"] == []
    assert "4 levels (H4)" in capsys.readouterr().out


BAD_TREES = {
    "missing class": ("root: {object: [apple, pear, lemon], background: [table, wall]}",
                      "dataset classes missing from the hierarchy: ['orange']"),
    "thing under stuff": ("root: {object: [apple, pear, lemon], background: [table, wall, orange]}",
                          "node 'root/background/orange': a thing class under 'background'"),
    "cycle": ("parents: {fruit: citrus, citrus: fruit, apple: fruit, pear: fruit, lemon: fruit, orange: fruit,"
              " table: background, wall: background}", "cycle: "),
    "unknown as leaf": ("root: {object: {fruit: [apple, pear, lemon, orange, plum]}, background: {s: [table, wall]}}",
                        None),  # plum becomes a marker: accepted
}


@pytest.mark.parametrize("case", sorted(BAD_TREES))
def test_bad_trees_are_one_line(fruit_root, tmp_path, capsys, case):
    tree_text, needle = BAD_TREES[case]
    cats = str(_split_record(fruit_root, tmp_path))
    capsys.readouterr()
    tree = tmp_path / "tree.yaml"
    tree.write_text(tree_text + "\n")
    rc = _tool("make_hierarchy").main(["--categories", cats, "--unknown", UNKNOWN, "--tree", str(tree),
                                       "--output", str(tmp_path / "h.yaml")])
    err = capsys.readouterr().err
    if needle is None:
        assert rc == 0, err
        return
    assert rc == 2 and needle in err and err.count("\n") == 1, err
    assert not (tmp_path / "h.yaml").exists() and not list(tmp_path.glob("*.checking"))


def test_an_unknown_class_not_in_the_dataset_is_one_line_for_the_hierarchy_tool(fruit_root, tmp_path, capsys):
    cats = str(_split_record(fruit_root, tmp_path))
    capsys.readouterr()
    rc = _tool("make_hierarchy").main(["--categories", cats, "--unknown", "kiwi", "--output", str(tmp_path / "h.yaml")])
    err = capsys.readouterr().err
    assert rc == 2 and "unknown class 'kiwi' is not a category" in err and err.count("\n") == 1


# ------------------------------------------------------------------------------- registration


@pytest.fixture
def fruit_files(fruit_root, tmp_path) -> dict:
    rec = _split_record(fruit_root, tmp_path)
    h = tmp_path / "h3.yaml"
    assert _tool("make_hierarchy").main(["--categories", str(rec), "--unknown", UNKNOWN, "--levels", "3",
                                         "--output", str(h)]) == 0
    base = fruit_root / "fruitstand"
    return {"rec": rec, "h": h, "base": base, "ann": rec.parent}


def _register(name: str, f: dict, **kw):
    args = {"hierarchy": str(f["h"]), "unknown_classes": [UNKNOWN], "categories": str(f["rec"])} | kw
    return register_openworld_panoptic(name, f["base"] / "images/val", f["base"] / "panoptic/val",
                                       f["ann"] / "fs_val_open.json", **args)


def _fresh(name: str) -> str:
    if name in DatasetCatalog.list():
        DatasetCatalog.remove(name)
        MetadataCatalog.remove(name)
    return name


def test_registration_sets_what_every_tool_reads(fruit_files):
    meta = _register(_fresh("t_fruit_open"), fruit_files, split_role="report")
    assert meta["known_classes"] == ["apple", "pear", "lemon", "orange", "table", "wall"]
    assert meta["thing_ids"] == [0, 1, 2, 3] and meta["unknown_contiguous_id"] == 7
    assert meta["held_out_classes"] == {5: "plum"} and meta["stuff_classes"][7] == "unknown"
    recs = DatasetCatalog.get("t_fruit_open")
    assert any(s["category_id"] == 7 and s["original_category_id"] == 5 for r in recs for s in r["segments_info"])
    with pytest.raises(ValueError, match="report split"):
        check_split("t_fruit_open")


def test_an_unsplit_file_loads_its_held_out_classes_as_unknown(fruit_files, fruit_root):
    meta = _register(_fresh("t_fruit_raw"), fruit_files)
    raw = fruit_root / "fruitstand/annotations/panoptic_val.json"
    recs = load_panoptic_json(raw, fruit_files["base"] / "images/val", fruit_files["base"] / "panoptic/val", meta)
    unk = [s for r in recs for s in r["segments_info"] if s["category_id"] == meta["unknown_contiguous_id"]]
    assert unk and all(s["original_category_id"] == 5 and s["isthing"] for s in unk)


def test_training_gives_unknown_segments_no_target(fruit_files, fruit_root):
    meta = _register(_fresh("t_fruit_raw_train"), fruit_files)
    raw = fruit_root / "fruitstand/annotations/panoptic_val.json"
    recs = load_panoptic_json(raw, fruit_files["base"] / "images/val", fruit_files["base"] / "panoptic/val", meta)
    rec = next(r for r in recs if any(s["category_id"] == 7 for s in r["segments_info"]))
    out = PanopticDatasetMapper(True, augmentations=[], image_format="RGB", unknown_id=7)(rec)
    classes = out["instances"].gt_classes.tolist()
    assert 7 not in classes and len(classes) == sum(s["category_id"] != 7 for s in rec["segments_info"])


@pytest.mark.parametrize("case", ["missing class", "thing under stuff", "cycle", "unknown not in dataset"])
def test_bad_registrations_are_one_line(fruit_files, tmp_path, case):
    h = tmp_path / "bad.yaml"
    trees = {
        "missing class": "root: {object: [apple, pear, lemon], background: [table, wall], ignored: []}",
        "thing under stuff": "root: {object: [apple, pear, lemon], background: [table, wall, orange], ignored: []}",
        "cycle": "root: {object: {object: [apple, pear, lemon, orange]}, background: {b: [table, wall]}, ignored: []}",
        "unknown not in dataset": fruit_files["h"].read_text(),
    }
    h.write_text(trees[case] + "\n")
    kw = {"unknown_classes": ["kiwi"]} if case == "unknown not in dataset" else {}
    with pytest.raises((HierarchyError, OpenWorldSpecError)) as e:
        _register(_fresh("t_bad"), fruit_files, hierarchy=str(h), **kw)
    msg = str(e.value)
    assert "\n" not in msg and "dataset 't_bad'" in msg
    assert {"missing class": "missing from the hierarchy: ['orange']", "thing under stuff": "a thing class under",
            "cycle": "cycle", "unknown not in dataset": "'kiwi' is not a category"}[case] in msg
    assert "t_bad" not in DatasetCatalog.list()  # nothing registered


def test_a_description_file_through_the_config_reaches_every_tool(fruit_files, tmp_path):
    desc = tmp_path / "ds.yaml"
    desc.write_text(f"root: {fruit_files['base']}\ncategories: {fruit_files['rec']}\nhierarchy: h3.yaml\n"
                    f"unknown_classes: [plum]\ndatasets:\n"
                    f"  t_desc_tune: {{images: images/val, panoptic: panoptic/val,\n"
                    f"                json: {fruit_files['ann']}/fs_val_open_tune.json, role: tune}}\n")
    cfg_file = tmp_path / "cfg.yaml"
    cfg_file.write_text(f'_BASE_: "{REPO}/configs/shapes_ow/hyp2former_mnv2.yaml"\n'
                        'DATASETS:\n  REGISTER: ["ds.yaml"]\n  TEST: ("t_desc_tune",)\n')
    cfg = hyp2former.load_config(str(cfg_file))  # the description is found beside the config
    assert "t_desc_tune" in DatasetCatalog.list() and len(DatasetCatalog.get("t_desc_tune")) >= 1
    check_split("t_desc_tune")  # a tuning split is accepted
    hyp2former.load_config(str(cfg_file))  # loading again replaces its own names
    assert MetadataCatalog.get("t_desc_tune").split_role == "tune" and cfg.DATASETS.REGISTER == ["ds.yaml"]


@pytest.mark.parametrize("text,needle", [
    ("hierarchy: h.yaml\ndatasets: {x: {images: a, panoptic: b, json: c}}\nunknown: [plum]\n",
     "unknown key(s) ['unknown']"),
    ("hierarchy: h.yaml\nunknown_classes: [plum]\ndatasets: {x: {images: a, panoptic: b, json: c}}\n",
     "'unknown_classes' needs 'categories'"),
    ("hierarchy: h.yaml\ndatasets: {x: {images: a, json: c}}\n", "missing key(s) ['panoptic']"),
    ("hierarchy: h.yaml\ndatasets: {shapes_ow_train: {images: a, panoptic: b, json: c}}\n", "already registered"),
])
def test_bad_descriptions_are_one_line(tmp_path, text, needle):
    desc = tmp_path / "d.yaml"
    desc.write_text(text)
    with pytest.raises(DatasetDescriptionError) as e:
        register_datasets_from_file(desc)
    assert needle in str(e.value) and "\n" not in str(e.value) and str(desc) in str(e.value)


# ------------------------------------------------------------------------------- data already split


def _stall(fruit_root: Path) -> Path:
    return fruit_root / "stall/annotations"


def test_tuning_splits_of_data_already_split_are_seeded_and_recorded(fruit_root, tmp_path, capsys):
    ann, out = _stall(fruit_root), tmp_path / "tune"
    before = {p.name: p.read_bytes() for p in ann.glob("panoptic_*.json")}
    args = ["--open-val", str(ann / "panoptic_val_open.json"), "--closed-val", str(ann / "panoptic_val_closed.json"),
            "--tune-fraction", "0.4", "--seed", "3", "--output", str(out), "--prefix", "st"]
    assert _split_main(*args) == 0
    assert "held-out classes (held_out_categories of" in capsys.readouterr().out
    rec = json.loads((out / "st_tune_split.json").read_text())
    for part in ("val_open", "val_closed"):
        src = json.loads((ann / f"panoptic_{part}.json").read_text())
        report, tune = (json.loads((out / f"st_{part}{s}.json").read_text()) for s in ("", "_tune"))
        ids = {i["id"] for i in src["images"]}
        r_ids, t_ids = {i["id"] for i in report["images"]}, {i["id"] for i in tune["images"]}
        assert r_ids and t_ids and r_ids.isdisjoint(t_ids) and r_ids | t_ids == ids
        assert report["categories"] == src["categories"] == tune["categories"]
        assert rec["images"][part] == len(r_ids) and rec["images"][f"{part}_tune"] == len(t_ids)
        digest = hashlib.sha256((ann / f"panoptic_{part}.json").read_bytes()).hexdigest()
        assert rec["sources"][part]["sha256"] == digest
        # the same images as the unsplit route's choice (split_val) with the same seed
        assert t_ids == {i for i in ids if _tune_share(i, 3) < 0.4}
    opened = json.loads((out / "st_val_open_tune.json").read_text())
    assert opened["held_out_categories"] == [{"id": 5, "name": UNKNOWN, "supercategory": "drupe"}]
    assert rec["held_out_categories"][0]["name"] == UNKNOWN and rec["seed"] == 3
    assert _split_main(*args) == 0 and json.loads((out / "st_tune_split.json").read_text()) == rec  # seeded
    assert {p.name: p.read_bytes() for p in ann.glob("panoptic_*.json")} == before  # inputs untouched


@pytest.mark.parametrize("case,needle", [
    ("overwrite", "is an input: writing the split there would replace it"),
    ("mixed", "--train-json belong to the other route"),
    ("empty", "the tuning part of"),
    ("closed alone", "--closed-val goes with --open-val"),
    ("held-out name on the unsplit route", "names plum in its held_out_categories: the data is already split"),
])
def test_bad_tuning_split_input_is_one_line_and_writes_nothing(fruit_root, tmp_path, capsys, case, needle):
    ann = _stall(fruit_root)
    open_val, closed_val = str(ann / "panoptic_val_open.json"), str(ann / "panoptic_val_closed.json")
    out = tmp_path / "o"
    args = {
        "overwrite": ["--open-val", open_val, "--tune-fraction", "0.4", "--output", str(ann), "--prefix", "panoptic"],
        "mixed": ["--open-val", open_val, "--train-json", open_val, "--tune-fraction", "0.4", "--output", str(out)],
        "empty": ["--open-val", open_val, "--tune-fraction", "0.001", "--output", str(out)],
        "closed alone": ["--closed-val", closed_val, "--train-json", open_val, "--val-json", open_val,
                         "--unknown", UNKNOWN, "--output", str(out)],
        "held-out name on the unsplit route": ["--train-json", str(ann / "panoptic_train.json"), "--val-json",
                                               open_val, "--unknown", UNKNOWN, "--output", str(out)],
    }[case]
    before = {p.name: p.read_bytes() for p in ann.iterdir()}
    capsys.readouterr()
    assert _split_main(*args) == 2
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1 and err.startswith("error: "), err
    assert not out.exists() and {p.name: p.read_bytes() for p in ann.iterdir()} == before


def test_the_hierarchy_tool_drafts_from_an_open_json_with_an_unknown_category(fruit_root, tmp_path, capsys):
    opened = _stall(fruit_root) / "panoptic_val_open.json"
    mk = _tool("make_hierarchy").main
    for extra in ([], ["--unknown", UNKNOWN]):  # held_out_categories marks plum, named or not
        h = tmp_path / f"h{len(extra)}.yaml"
        assert mk(["--categories", str(opened), "--levels", "3", "--output", str(h), *extra]) == 0
        text = h.read_text()
        assert "{held_out: plum}" in text and "unknown" not in text.split("Edit freely")[-1]
        assert mk(["--check", str(h), "--categories", str(opened)]) == 0
    assert "1 held out" in capsys.readouterr().out


def test_registration_reads_held_out_categories_and_the_datas_unknown_id(fruit_root, tmp_path):
    base = fruit_root / "stall"
    h = tmp_path / "h3.yaml"
    assert _tool("make_hierarchy").main(["--categories", str(base / "annotations/panoptic_val_open.json"),
                                         "--levels", "3", "--output", str(h)]) == 0
    # no categories given: the open JSON's own lists; no unknown_classes: held_out_categories names plum
    meta = register_openworld_panoptic(_fresh("t_stall_open"), base / "images/val_open", base / "panoptic/val_open",
                                       base / "annotations/panoptic_val_open.json", hierarchy=str(h))
    assert meta["held_out_classes"] == {5: UNKNOWN} and meta["unknown_dataset_id"] == PRESPLIT_UNKNOWN_ID
    assert meta["known_classes"] == ["apple", "pear", "lemon", "orange", "table", "wall"]
    segs = [s for r in DatasetCatalog.get("t_stall_open") for s in r["segments_info"]]
    assert any(s["category_id"] == meta["unknown_contiguous_id"] and s["original_category_id"] == 5 for s in segs)
    # the training JSON with the open JSON as categories, plum named: the same contiguous ids
    train = register_openworld_panoptic(_fresh("t_stall_train"), base / "images/train", base / "panoptic/train",
                                        base / "annotations/panoptic_train.json", hierarchy=str(h),
                                        unknown_classes=[UNKNOWN],
                                        categories=base / "annotations/panoptic_val_open.json")
    assert train["thing_dataset_id_to_contiguous_id"] == meta["thing_dataset_id_to_contiguous_id"]
    assert train["held_out_classes"] == {5: UNKNOWN}
    with pytest.raises(OpenWorldSpecError, match="'kiwi' is not a category"):  # still checked
        register_openworld_panoptic(_fresh("t_stall_bad"), base / "images/train", base / "panoptic/train",
                                    base / "annotations/panoptic_train.json", hierarchy=str(h),
                                    unknown_classes=["kiwi"], categories=base / "annotations/panoptic_val_open.json")


def test_a_pre_split_training_json_without_categories_names_the_key_and_the_open_json(fruit_root, tmp_path):
    """The training JSON of pre-split data lacks the held-out class the hierarchy marks: the
    message names the missing ``categories:`` key and the open JSON to point it at."""
    base = fruit_root / "stall"
    h = tmp_path / "h3.yaml"
    assert _tool("make_hierarchy").main(["--categories", str(base / "annotations/panoptic_val_open.json"),
                                         "--levels", "3", "--output", str(h)]) == 0
    with pytest.raises(HierarchyError) as e:
        register_openworld_panoptic(_fresh("t_stall_nocats"), base / "images/train", base / "panoptic/train",
                                    base / "annotations/panoptic_train.json", hierarchy=str(h))
    msg = str(e.value)
    assert f"'{UNKNOWN}'" in msg and "'categories:'" in msg and "held_out_categories" in msg and "val_open" in msg
    assert "panoptic_train.json" in msg and "\n" not in msg


@pytest.mark.parametrize("held,needle", [
    ([{"id": "5", "name": "plum"}], "held_out_categories[0] is"),
    ([{"id": 1, "name": "plum"}], "names id 1 'plum', its categories 'apple'"),
    ({"id": 5}, "'held_out_categories' is a list"),
])
def test_a_malformed_held_out_list_is_one_line(fruit_root, tmp_path, held, needle):
    data = json.loads((_stall(fruit_root) / "panoptic_val_open.json").read_text())
    data["held_out_categories"] = held
    bad = tmp_path / "open.json"
    bad.write_text(json.dumps(data))
    with pytest.raises(OpenWorldSpecError) as e:
        register_openworld_panoptic(_fresh("t_stall_held"), tmp_path, tmp_path, bad, hierarchy="shapes_ow.yaml")
    assert needle in str(e.value) and "\n" not in str(e.value)


# ------------------------------------------------------------------------------- EOPSN's protocols


def test_eopsn_lists_are_nested_coco_things_of_the_stated_sizes():
    lists = {k: coco_openworld_unknown(protocol=f"eopsn_k{k}") for k in EOPSN_KS}
    assert {k: len(v) for k, v in lists.items()} == {5: 4, 10: 8, 20: 16}  # 5 / 10 / 20 % of 80 things
    assert set(lists[5]) < set(lists[10]) < set(lists[20])
    things = {c["name"] for c in coco_categories() if c["isthing"]}
    assert set(lists[20]) <= things
    for k in EOPSN_KS:
        for split in ("train", "val"):
            meta = MetadataCatalog.get(f"coco_2017_{split}_panoptic_eopsn_k{k}")
            assert len(meta.known_classes) == 133 - len(lists[k]) and meta.gt_protocol == f"EOPSN K{k}"
            assert set(meta.held_out_classes.values()) == set(lists[k])


def test_eopsn_table_uses_its_three_way_split():
    res = {f"{m}{s}": v for s, v in (("", 1.0), ("_th", 2.0), ("_unk", 3.0), ("_st", 4.0)) for m in ("PQ", "SQ", "RQ")}
    rows = {ln.split("|")[1].strip(): float(ln.split("|")[2]) for ln in eopsn_table(res).splitlines()[2:]}
    assert rows == {"All": 1.0, "Known Things": 2.0, "Unknown Things": 3.0, "Stuff": 4.0}


def test_the_eopsn_split_on_a_coco_tree(tmp_path):
    coco = build_coco(tmp_path)
    from hyp2former_data.prepare_coco_cli import main

    assert main(["--coco-root", str(coco), "--protocol", "eopsn_k5"]) == 0  # K5 holds out car
    ann = coco / "annotations"
    train = json.loads((ann / "panoptic_train2017_eopsn_k5.json").read_text())
    orig = json.loads((ann / "panoptic_train2017.json").read_text())
    car = next(c["id"] for c in coco_categories() if c["name"] == "car")
    assert len(train["images"]) == len(orig["images"])  # every training image kept
    assert not any(s["category_id"] == car for a in train["annotations"] for s in a["segments_info"])
    val = json.loads((ann / "panoptic_val2017_eopsn_k5.json").read_text())
    assert len(val["images"]) == len(json.loads((ann / "panoptic_val2017.json").read_text())["images"])
    assert any(s.get("original_category_id") == car and s["category_id"] == 201
               for a in val["annotations"] for s in a["segments_info"])
