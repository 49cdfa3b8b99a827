"""The paper's real benchmarks end to end, on replicas of the downloads (``tests/replicas.py``):
the preparation commands of ``datasets/README.md`` run verbatim, every registered real name loads,
every Cityscapes and COCO config trains and evaluates, the demo and the export name ``unknown``
segments, and ``python tools/check_data.py`` finds planted defects.

The replicas live under a folder whose name has a ``.`` (detectron2's own Cityscapes loader
breaks there; ours must not).
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest
from replicas import LOSTANDFOUND_TRUTH, build_all

from hyp2former.experiments.defaults import ANOMALY_MAP
from hyp2former_eval.files import read_id_png

REPO = Path(__file__).resolve().parent.parent
DOC = REPO / "datasets" / "README.md"
CONFIGS = (sorted((REPO / "configs" / "cityscapes").glob("*.yaml")) + sorted((REPO / "configs" / "coco").glob("*.yaml"))
           + sorted((REPO / "configs" / "coco" / "eopsn").glob("*.yaml")))
NAMES = {  # registered name -> images in the replica
    "cityscapes_fine_panoptic_train_ow": 4, "cityscapes_fine_panoptic_val_ow": 4,
    "lostandfound_test_panoptic_all_obstacles": 5, "lostandfound_test_panoptic_no_known": 5,
    "lostandfound_test_panoptic_smiyc_no_known": 3,
    "coco_2017_train_panoptic_ow": 3, "coco_2017_val_panoptic_ow_open": 2, "coco_2017_val_panoptic_ow_closed": 3,
    # EOPSN's protocols keep every image: 4 train, 5 val.
    **{f"coco_2017_{s}_panoptic_eopsn_k{k}": n for k in (5, 10, 20) for s, n in (("train", 4), ("val", 5))},
}
# Sizes only: the R50 recipes as they are, at 64-128 px with a narrow head, two iterations.
SMALL = [
    "MODEL.WEIGHTS", "", "MODEL.DEVICE", "cpu",
    "MODEL.SEM_SEG_HEAD.CONVS_DIM", "32", "MODEL.SEM_SEG_HEAD.MASK_DIM", "32",
    "MODEL.SEM_SEG_HEAD.TRANSFORMER_ENC_LAYERS", "1",
    "MODEL.SEM_SEG_HEAD.DEFORMABLE_TRANSFORMER_ENCODER_DIM_FEEDFORWARD", "64",
    "MODEL.MASK_FORMER.HIDDEN_DIM", "32", "MODEL.MASK_FORMER.DIM_FEEDFORWARD", "64",
    "MODEL.MASK_FORMER.NUM_OBJECT_QUERIES", "8", "MODEL.MASK_FORMER.DEC_LAYERS", "3",
    "MODEL.MASK_FORMER.TRAIN_NUM_POINTS", "256",
    "SOLVER.IMS_PER_BATCH", "2", "SOLVER.MAX_ITER", "2", "SOLVER.STEPS", "()", "SOLVER.WARMUP_ITERS", "0",
    "SOLVER.CHECKPOINT_PERIOD", "100000",
    "INPUT.MIN_SIZE_TEST", "64", "INPUT.MAX_SIZE_TEST", "128", "DATALOADER.NUM_WORKERS", "0",
]
SMALL_CITYSCAPES = ["INPUT.CROP.SIZE", "(64, 128)", "INPUT.MIN_SIZE_TRAIN", "(64, 96)", "INPUT.MAX_SIZE_TRAIN", "256"]
SMALL_COCO = ["INPUT.IMAGE_SIZE", "64"]


def tool_env(root: Path) -> dict:
    """The environment of a user who activated the project's venv and set DETECTRON2_DATASETS.
    Two tools run at once on two cores here, so each gets one thread."""
    env = dict(os.environ, DETECTRON2_DATASETS=str(root), OMP_NUM_THREADS="1",
               PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}")
    env.pop("CITYSCAPES_DATASET", None)
    return env


def run(cmd: list[str] | str, root: Path, timeout: int = 600, **kw) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, cwd=REPO, env=tool_env(root), capture_output=True, text=True, timeout=timeout, **kw)


def doc_commands(doc: Path = DOC) -> list[str]:
    """The ``bash`` blocks of a document, in order."""
    return re.findall(r"^```bash\n(.*?)^```", doc.read_text(), flags=re.S | re.M)


@pytest.fixture(scope="session")
def replica(tmp_path_factory) -> Path:
    """The three replicas, prepared by the commands of datasets/README.md (each must exit 0)."""
    root = tmp_path_factory.mktemp("data.v")  # a '.' in the dataset path
    build_all(root)
    commands = doc_commands()
    assert len(commands) >= 3, "datasets/README.md lost its preparation commands"
    for cmd in commands:
        res = run(["bash", "-euo", "pipefail", "-c", cmd], root)
        assert res.returncode == 0, f"documented command failed: {cmd}\n{res.stdout[-2000:]}\n{res.stderr[-3000:]}"
    return root


def test_every_documented_command_runs_without_an_active_venv():
    """Each command of datasets/README.md is written with its .venv/bin/ path, cityscapesscripts'
    included (a fresh shell has no ``csCreatePanopticImgs`` on its PATH)."""
    blocks = re.findall(r"^```(?:bash|shell)\n(.*?)^```", DOC.read_text(), flags=re.S | re.M)
    lines = [ln.strip() for b in blocks for ln in b.replace("\\\n", " ").splitlines()]  # continuations joined
    commands = [re.sub(r"^(\w+=\S+\s+)+", "", ln) for ln in lines  # less VAR=value prefixes
                if ln and not ln.startswith(("for ", "done", "#"))]
    assert len(commands) >= 5
    bare = [c for c in commands if not c.startswith(".venv/bin/")]
    assert not bare, bare
    assert "CITYSCAPES_DATASET=$DETECTRON2_DATASETS/cityscapes .venv/bin/csCreatePanopticImgs" in DOC.read_text()


def test_documented_preparation_writes_what_the_registrations_read(replica):
    gt = replica / "cityscapes" / "gtFine"
    for split in ("train", "val"):
        assert (gt / f"cityscapes_panoptic_{split}.json").is_file() and (gt / f"cityscapes_panoptic_{split}").is_dir()
    assert not list(gt.glob("*/*/*_labelTrainIds.png"))  # our names do not need them
    for p in ("all_obstacles", "no_known", "smiyc_no_known"):
        assert (replica / "lostandfound" / "annotations" / f"panoptic_lostandfound_test_{p}.json").is_file()
    for js in ("panoptic_train2017_openworld.json", "panoptic_val2017_openworld_open.json",
               "panoptic_val2017_openworld_closed.json"):
        assert (replica / "coco" / "annotations" / js).is_file()


def test_every_registered_real_name_loads(replica):
    code = ("import json, hyp2former; from detectron2.data import DatasetCatalog, MetadataCatalog\n"
            f"out = {{}}\nfor n in {sorted(NAMES)!r}:\n"
            "    recs = DatasetCatalog.get(n); m = MetadataCatalog.get(n)\n"
            "    out[n] = {'n': len(recs), 'segs': [s for r in recs for s in r['segments_info']],\n"
            "              'files': [(r['file_name'], r['pan_seg_file_name']) for r in recs],\n"
            "              'thing_classes': len(m.thing_classes), 'unknown': m.unknown_contiguous_id,\n"
            "              'name': m.stuff_classes[m.unknown_contiguous_id]}\n"
            "print(json.dumps(out))")
    res = run([sys.executable, "-c", code], replica)
    assert res.returncode == 0, res.stderr[-3000:]
    out = json.loads(res.stdout.strip().splitlines()[-1])
    for name, n in NAMES.items():
        got = out[name]
        assert got["n"] == n, (name, got["n"])
        assert all(Path(a).is_file() and Path(b).is_file() for a, b in got["files"]), name
        assert got["name"] == "unknown" and got["thing_classes"] > got["unknown"]  # no IndexError when naming it
    cs = out["cityscapes_fine_panoptic_train_ow"]
    assert cs["unknown"] == 20 and cs["thing_classes"] == 21
    crowd = [s for s in cs["segs"] if s["iscrowd"]]
    assert {s["category_id"] for s in crowd} == {11, 13}  # persongroup, cargroup (contiguous person, car)
    assert sum(not s["iscrowd"] and s["category_id"] == 13 for s in cs["segs"]) == 2 * 4  # two cars per frame
    coco_open = out["coco_2017_val_panoptic_ow_open"]
    assert sum(s["category_id"] == coco_open["unknown"] for s in coco_open["segs"]) == 2
    # EOPSN K5 holds out car (COCO id 3): VOID in training, `unknown` (class kept) in val.
    k5_train, k5_val = out["coco_2017_train_panoptic_eopsn_k5"], out["coco_2017_val_panoptic_eopsn_k5"]
    assert not any(s["category_id"] == k5_train["unknown"] or s.get("original_category_id") for s in k5_train["segs"])
    assert any(s["category_id"] == k5_val["unknown"] and s.get("original_category_id") == 3 for s in k5_val["segs"])


def test_lostandfound_protocols_on_the_replica(replica):
    ann = replica / "lostandfound" / "annotations"
    for protocol, truth in LOSTANDFOUND_TRUTH.items():
        data = json.loads((ann / f"panoptic_lostandfound_test_{protocol}.json").read_text())
        assert data["info"]["protocol"] == protocol
        got = {img["file_name"].split("/")[1][: -len("_leftImg8bit.png")]:
               sum(s["category_id"] == 201 for s in a["segments_info"])
               for img, a in zip(data["images"], data["annotations"])}
        assert got == truth, protocol


def test_a_cityscapes_config_run_names_the_lostandfound_protocol(trained):
    log = (trained["hyp2former_R50_h4"] / "eval.log").read_text()
    assert "lostandfound_test_panoptic_all_obstacles (5 images, protocol Lost&Found all_obstacles)" in log


def test_lostandfound_reports_segmentmeifyoucans_metrics_beside_pq(trained):
    """The R50 H4 run is evaluated with the default anomaly map (EVAL_EXTRA): its Lost&Found results
    hold the pixel and both component views, and the log prints them under the PQ table; the
    Cityscapes split, without ground-truth unknowns, has none."""
    res = json.loads((trained["hyp2former_R50_h4"] / "eval" / "eval_metrics.json").read_text())
    lf = res["lostandfound_test_panoptic_all_obstacles"]["panoptic_seg"]
    for k in ("pixel/AUPRC", "pixel/FPR95", "pixel/AUROC", "map/sIoU", "segments/sIoU", "segments/mean_F1"):
        assert f"anomaly/{k}" in lf, k
    assert 0 <= lf["anomaly/pixel/AUROC"] <= 100 and 0 <= lf["anomaly/pixel/FPR95"] <= 100
    assert not any(k.startswith("anomaly/") for k in res["cityscapes_fine_panoptic_val_ow"]["panoptic_seg"])
    log = (trained["hyp2former_R50_h4"] / "eval.log").read_text()
    assert "SegmentMeIfYouCan's metrics on lostandfound_test_panoptic_all_obstacles (SegEval-ObstacleTrack" in log
    assert "| Pixels (anomaly map) |" in log and "| Components (unknown segments) |" in log


def test_the_anomaly_maps_are_compared_on_the_lostandfound_replica(trained, replica, tmp_path):
    """``tools/compare_anomaly_maps.py`` on the Cityscapes-trained R50 H4 run and the Lost&Found
    replica (its real layout): every dense map of hierarchy mining, RbA's first, each scored with
    an interval and paired against RbA's on the same frames (the figures of a two-iteration model
    mean nothing; the route does)."""
    out = tmp_path / "maps"
    r = run([sys.executable, "-W", "ignore", "tools/compare_anomaly_maps.py", "--model",
             str(trained["hyp2former_R50_h4"]), "--dataset", "lostandfound_test_panoptic_all_obstacles",
             "--resamples", "50", "--output", str(out)], replica)
    assert r.returncode == 0, r.stderr[-3000:]
    (res,) = json.loads((out / "anomaly_maps.json").read_text())
    assert list(res["maps"]) == ["rba", "dense", "hierarchy", "max_softmax", "max_logit"] and res["images"] == 5
    for kind, row in res["maps"].items():
        assert 0 <= row["pixel/AUROC"]["value"] <= 100, kind
        assert ("difference" in row["pixel/AUROC"]) == (kind != "rba"), kind
    assert "| `hierarchy` |" in (out / "anomaly_maps.md").read_text()


# Evaluation options of one run beyond the shared ones: the road-anomaly view needs the model's map
# (a run that --eval-only evaluates, one of DEMO_RUNS).
EVAL_EXTRA = {"hyp2former_R50_h4": ["MODEL.HYP2FORMER.MINING.ANOMALY_MAP", ANOMALY_MAP]}  # the default map


def _train_and_evaluate(config: Path, root: Path, out: Path) -> tuple[Path, str]:
    """One config, trained two iterations. The two runs the demo and export test reads (and the
    anomaly-map run of EVAL_EXTRA) train as the recipe ships (SOLVER.AMP on: bfloat16 autocast on
    a CPU) and are evaluated by ``--eval-only`` from their checkpoint; the others train in
    float32 (bfloat16 convolutions run some 150 times slower on a CPU without bfloat16 units,
    docs/BENCHMARKS.md) and are evaluated by the evaluation that ends training, which
    ``tools/train_net.py`` writes to ``eval_metrics.json`` as ``--eval-only`` does. Either way the
    results land in ``out/eval/`` and the log of the evaluation in ``out/eval.log``."""
    opts = SMALL + (SMALL_CITYSCAPES if config.parent.name == "cityscapes" else SMALL_COCO)
    out.mkdir(parents=True, exist_ok=True)
    if config.stem not in DEMO_RUNS:
        one = run([sys.executable, "tools/train_net.py", "--config-file", str(config), *opts,
                   "SOLVER.AMP.ENABLED", "False", "OUTPUT_DIR", str(out / "eval")], root)
        (out / "train.log").write_text(one.stdout + one.stderr)
        (out / "eval.log").write_text(one.stdout + one.stderr)
        for ckpt in (out / "eval").glob("*.pth"):  # some 270 MB each (optimiser state included)
            ckpt.unlink()
        return out, "" if one.returncode == 0 else f"{config.name}: training failed\n{one.stderr[-3000:]}"
    # Training evaluates nothing at its end (no test sets): --eval-only below evaluates both.
    train = run([sys.executable, "tools/train_net.py", "--config-file", str(config), *opts, "OUTPUT_DIR", str(out),
                 "DATASETS.TEST", "()"], root)
    (out / "train.log").write_text(train.stdout + train.stderr)
    if train.returncode != 0:
        return out, f"{config.name}: training failed\n{train.stderr[-3000:]}"
    ev = run([sys.executable, "tools/train_net.py", "--config-file", str(config), "--eval-only",
              *opts, *EVAL_EXTRA.get(config.stem, []), "MODEL.WEIGHTS", str(out / "model_final.pth"),
              "OUTPUT_DIR", str(out / "eval")], root)
    (out / "eval.log").write_text(ev.stdout + ev.stderr)
    if ev.returncode != 0:
        return out, f"{config.name}: --eval-only failed\n{ev.stderr[-3000:]}"
    return out, ""


@pytest.fixture(scope="session")
def trained(replica, tmp_path_factory) -> dict[str, Path]:
    """Every config under configs/cityscapes and configs/coco, trained two iterations on its
    replica and evaluated (:func:`_train_and_evaluate`; two at a time)."""
    assert set(EVAL_EXTRA) <= DEMO_RUNS
    work = tmp_path_factory.mktemp("real_runs")
    with ThreadPoolExecutor(2) as pool:
        results = list(pool.map(lambda c: _train_and_evaluate(c, replica, work / c.stem), CONFIGS))
    failures = [msg for _, msg in results if msg]
    assert not failures, "\n\n".join(failures)
    return {c.stem: out for c, (out, _) in zip(CONFIGS, results)}


def test_every_real_config_trains_and_evaluates_known_and_unknown(trained):
    assert len(CONFIGS) >= 15
    for config in CONFIGS:
        res = json.loads((trained[config.stem] / "eval" / "eval_metrics.json").read_text())
        if config.parent.name == "eopsn":  # one split of every val image, scored three ways
            name = f"coco_2017_val_panoptic_eopsn_{config.stem.rsplit('_', 1)[1]}"
            res = {name: res}  # detectron2 returns one dataset's results unkeyed
            assert all(math.isfinite(res[name]["panoptic_seg"][k]) for k in ("PQ", "PQ_th", "PQ_st", "PQ_unk"))
            log = (trained[config.stem] / "eval.log").read_text()
            assert f"As EOPSN reports it (EOPSN K{name.rsplit('_k', 1)[1]})" in log and "| Unknown Things |" in log
            continue
        if config.parent.name == "cityscapes":
            known, unknown = "cityscapes_fine_panoptic_val_ow", "lostandfound_test_panoptic_all_obstacles"
        else:
            known, unknown = "coco_2017_val_panoptic_ow_closed", "coco_2017_val_panoptic_ow_open"
        assert set(res) == {known, unknown}, config.name
        assert all(math.isfinite(res[known]["panoptic_seg"][k]) for k in ("PQ", "PQ_th", "PQ_st")), config.name
        assert math.isfinite(res[unknown]["panoptic_seg"]["PQ_unk"]), config.name


# Every remaining query an unknown candidate, none kept as known: a two-iteration model then
# predicts unknowns, so the naming of unknown segments is exercised.
FORCE_UNKNOWN = ["MODEL.HYP2FORMER.MINING.MODE", "all_remaining", "MODEL.MASK_FORMER.TEST.OBJECT_MASK_THRESHOLD", "1.0",
                 "MODEL.MASK_FORMER.TEST.OVERLAP_THRESHOLD", "0.0"]


# Both export formats, one per dataset (an R50 ONNX export takes about two minutes here).
DEMO_EXPORTS = [("cityscapes/hyp2former_R50_h4", "onnx"), ("coco/hyp2former_R50_ow", "torchscript")]
DEMO_RUNS = {config.split("/")[1] for config, _ in DEMO_EXPORTS}


@pytest.mark.parametrize("config,fmt", DEMO_EXPORTS)
def test_demo_and_export_name_unknown_segments(trained, replica, tmp_path, config, fmt):
    group, stem = config.split("/")
    cfg = REPO / "configs" / group / f"{stem}.yaml"
    small = SMALL + (SMALL_CITYSCAPES if group == "cityscapes" else SMALL_COCO)
    opts = small[small.index("MODEL.DEVICE"):] + ["MODEL.WEIGHTS", str(trained[stem] / "model_final.pth")]
    image = next((replica / ("lostandfound/leftImg8bit/test" if group == "cityscapes" else "coco/val2017")).rglob(
        "*_leftImg8bit.png" if group == "cityscapes" else "*.jpg"))
    demo = run([sys.executable, "tools/demo.py", "--config-file", str(cfg), "--input", str(image),
                "--output", str(tmp_path / "demo"), "--opts", *opts, *FORCE_UNKNOWN], replica)
    assert demo.returncode == 0, demo.stderr[-3000:]
    segs = json.loads(next((tmp_path / "demo").glob("*_segments.json")).read_text())["segments"]
    assert any(s["unknown"] and s["class"] == "unknown" for s in segs), segs
    assert all(s["class"] != "unknown" for s in segs if not s["unknown"])
    exp = run([sys.executable, "tools/export_model.py", "--config-file", str(cfg), "--format", fmt,
               "--output", str(tmp_path / "export"), "--opts", *opts, *FORCE_UNKNOWN], replica)
    assert exp.returncode == 0, exp.stderr[-3000:]
    spec = json.loads((tmp_path / "export" / "runtime.json").read_text())
    assert spec["unknown"]["name"] == "unknown" and len(spec["classes"]) == (19 if group == "cityscapes" else 117)
    rt = run([sys.executable, "-m", "hyp2former_runtime", str(tmp_path / "export"), str(image),
              "--output", str(tmp_path / "rt")], replica)
    assert rt.returncode == 0, rt.stderr[-3000:]
    preds = json.loads((tmp_path / "rt" / "predictions.json").read_text())
    unknown = [s for a in preds["annotations"] for s in a["segments_info"]
               if s["category_id"] == spec["unknown"]["dataset_id"]]
    assert unknown, preds
    for name in CHAIN_SPLITS[group]:
        _chain_scores_as_detectron2(replica, tmp_path, cfg, opts + FORCE_UNKNOWN, name)


# The splits each export's chain is scored on: Lost&Found's frames in the Cityscapes layout; COCO's
# open val split, which holds the two real COCO val2017 images of tests/data/coco_panoptic_sample.
# Cityscapes' own val JSON lists no `unknown`: there the file evaluator refuses the predicted
# unknowns in one line that names the fix.
CHAIN_SPLITS = {"cityscapes": ("lostandfound_test_panoptic_all_obstacles", "cityscapes_fine_panoptic_val_ow"),
                "coco": ("coco_2017_val_panoptic_ow_open",)}
CLOSED_JSON = {"cityscapes_fine_panoptic_val_ow"}


def _chain_scores_as_detectron2(replica: Path, tmp_path: Path, cfg: Path, opts: list[str], name: str) -> None:
    """docs/DEPLOY.md's chain on a real dataset format: the runtime on every image of the split
    with ``--gt-json`` (the dataset's own JSON), then ``python -m hyp2former_eval`` on what it
    wrote; its PQ and false unknowns equal the detectron2 evaluator's (``tools/train_net.py
    --eval-only``) on the same model, settings and images, and its predictions are the detectron2
    evaluator's (``TEST.PREDICTIONS_DIR``): every image's categories pixel for pixel (the export's
    check found its panoptic output exact)."""
    code = ("import json, hyp2former; from detectron2.data import DatasetCatalog, MetadataCatalog\n"
            f"m = MetadataCatalog.get({name!r})\n"
            "print(json.dumps({'json': m.panoptic_json, 'pngs': m.panoptic_root,\n"
            f"                  'files': [r['file_name'] for r in DatasetCatalog.get({name!r})]}}))")
    meta = run([sys.executable, "-c", code], replica)
    assert meta.returncode == 0, meta.stderr[-3000:]
    paths = json.loads(meta.stdout.strip().splitlines()[-1])
    gt = json.loads(Path(paths["json"]).read_text())
    files = paths["files"]  # the split's own image files, in its layout
    chain = tmp_path / name / "chain"
    rt = run([sys.executable, "-m", "hyp2former_runtime", str(tmp_path / "export"), *files, "--gt-json", paths["json"],
              "--output", str(chain)], replica)
    assert rt.returncode == 0, rt.stderr[-3000:]
    ev = run([sys.executable, "-m", "hyp2former_eval", "--gt-json", paths["json"], "--gt-folder", paths["pngs"],
              "--pred-json", str(chain / "predictions.json"), "--pred-folder", str(chain / "panoptic"),
              "--output", str(chain / "report.json")], replica)
    if name in CLOSED_JSON:
        lines = ev.stderr.strip().splitlines()
        assert ev.returncode == 2 and len(lines) == 1 and "lack; score them against the split's JSON" in lines[0], \
            ev.stderr[-3000:]
        return
    assert ev.returncode == 0, ev.stderr[-3000:]
    report = json.loads((chain / "report.json").read_text())
    d2 = run([sys.executable, "tools/train_net.py", "--config-file", str(cfg), "--eval-only", *opts,
              "DATASETS.TEST", f"('{name}',)", "TEST.PREDICTIONS_DIR", str(tmp_path / name / "d2_predictions"),
              "OUTPUT_DIR", str(tmp_path / name / "d2")], replica)
    assert d2.returncode == 0, d2.stderr[-3000:]
    res = json.loads((tmp_path / name / "d2" / "eval_metrics.json").read_text())
    res = res.get(name, res)["panoptic_seg"]
    for ours, theirs in (("PQ_known", "PQ"), ("PQ_unk", "PQ_unk"), ("PQ_all", "PQ_all"), ("SQ_unk", "SQ_unk")):
        assert report["percent"][ours] == pytest.approx(res[theirs], abs=1e-6), (name, ours)
    for place, n in report["false_unknowns"].items():
        assert res[f"false_unknown/{place}"] == n, (name, place)
    # The same segments on the same pixels: each image's map of categories, runtime against detectron2.
    d2_preds = tmp_path / name / "d2_predictions" / name
    theirs = {a["image_id"]: a for a in json.loads((d2_preds / "predictions.json").read_text())["annotations"]}
    ours_anns = json.loads((chain / "predictions.json").read_text())["annotations"]
    assert sorted(a["image_id"] for a in ours_anns) == sorted(theirs) == sorted(i["id"] for i in gt["images"])
    segments = 0
    for a in ours_anns:
        maps = []
        for folder, ann in ((chain / "panoptic", a), (d2_preds / "panoptic", theirs[a["image_id"]])):
            ids = read_id_png(folder / ann["file_name"])
            lookup = {s["id"]: s["category_id"] for s in ann["segments_info"]}
            maps.append(np.vectorize(lambda i, lk=lookup: lk.get(int(i), -1))(ids))
        assert np.array_equal(maps[0], maps[1]), (name, a["image_id"])
        segments += len(a["segments_info"])
    assert segments > 0, name  # the forced unknowns make segments
    spec = json.loads((tmp_path / "export" / "runtime.json").read_text())
    assert all(row["postprocess_max_abs_diff"]["panoptic"] == 0 for row in spec["checked"])


# --------------------------------------------------------------------------- tools/check_data.py


def check(root: Path, *names: str) -> subprocess.CompletedProcess:
    return run([sys.executable, str(REPO / "tools" / "check_data.py"), *names], root)


@pytest.fixture
def defect_copy(replica, tmp_path) -> Path:
    root = tmp_path / "data"
    shutil.copytree(replica, root, symlinks=True)
    return root


def test_check_passes_the_prepared_replica_and_names_partial_counts(replica):
    res = check(replica, "coco", "cityscapes", "lostandfound", "--partial")
    assert res.returncode == 0, res.stderr
    assert "protocol Lost&Found no_known" in res.stdout
    full = check(replica, "cityscapes")
    assert full.returncode == 2
    assert "4 images, the complete release gives 2,975" in full.stderr


def _one_error(res: subprocess.CompletedProcess) -> str:
    assert res.returncode == 2, (res.stdout, res.stderr)
    errors = [ln for ln in res.stderr.splitlines() if ln.startswith("error:")]
    assert len(errors) == 1 and "Traceback" not in res.stderr, res.stderr
    return errors[0]


def test_check_finds_a_missing_png(defect_copy):
    png = next((defect_copy / "cityscapes" / "gtFine" / "cityscapes_panoptic_val").glob("*.png"))
    png.unlink()
    line = _one_error(check(defect_copy, "cityscapes_fine_panoptic_val_ow", "--partial"))
    assert png.name in line and "csCreatePanopticImgs" in line


def test_check_finds_a_truncated_json(defect_copy):
    js = defect_copy / "coco" / "annotations" / "panoptic_val2017_openworld_open.json"
    js.write_text(js.read_text()[:500])
    line = _one_error(check(defect_copy, "coco_2017_val_panoptic_ow_open", "--partial"))
    assert "not valid JSON" in line and "prepare_coco_openworld.py" in line


def test_check_finds_a_wrong_category_id(defect_copy):
    js = defect_copy / "lostandfound" / "annotations" / "panoptic_lostandfound_test_no_known.json"
    data = json.loads(js.read_text())
    data["annotations"][0]["segments_info"][0]["category_id"] = 999
    js.write_text(json.dumps(data))
    line = _one_error(check(defect_copy, "lostandfound_test_panoptic_no_known", "--partial"))
    assert "category 999" in line and "prepare_lostandfound.py" in line and "--protocol no_known" in line


def test_check_explains_detectron2s_loader_on_a_dotted_path(replica):
    assert "." in str(replica)
    line = _one_error(check(replica, "cityscapes_fine_panoptic_train", "--partial"))
    assert "first '.'" in line and "cityscapes_fine_panoptic_train_ow" in line


def test_missing_cityscapes_preparation_names_the_command(tmp_path):
    root = tmp_path / "bare"
    (root / "cityscapes" / "leftImg8bit" / "val").mkdir(parents=True)
    line = _one_error(check(root, "cityscapes_fine_panoptic_val_ow"))
    assert "cityscapes_panoptic_val.json" in line and "csCreatePanopticImgs" in line
