"""Export for deployment: exported graphs against the eager model, the runtime's panoptic result
against ``DefaultPredictor``'s, exported PQ against eager PQ, the runtime without detectron2 or
torch, and the NumPy resize against Pillow's. Each comparison has a negative control."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import onnx
import pytest
import torch
from detectron2.data import DatasetCatalog, MetadataCatalog
from detectron2.data import transforms as T
from detectron2.engine import DefaultPredictor
from detectron2.modeling import build_model
from hypothesis import given, settings
from hypothesis import strategies as st
from PIL import Image

from conftest import REPO, TEST_DATA, tiny_cfg
from hyp2former import model_zoo
from hyp2former.export import export_model
from hyp2former.export.exporter import OPSET
from hyp2former.export.modules import ExportableNetwork
from hyp2former.export.verify import runtime_predictions
from hyp2former.model_zoo.regression import open_world_gt, stored_reports, subset_dataset
from hyp2former_runtime import PanopticRuntime, resize_bilinear, shortest_edge_size
from hyp2former_runtime.backends import load_backend

MODELS = model_zoo.list_models()
TOL = 1e-4  # fp32 exported vs eager network outputs
PIXEL_TOL = 1e-4  # share of pixels where exported and eager panoptic maps may differ (near ties)
COCO_PHOTOS = sorted((TEST_DATA / "coco_panoptic_sample" / "val2017").glob("*.jpg"))
SEGMENT_KEYS = ("id", "category_id", "isthing", "query")
ZOO_SIZES = ("128x128", "96x160")


# ---------------------------------------------------------------- preprocessing (no model)

@settings(max_examples=60, deadline=None)
@given(h=st.integers(1, 40), w=st.integers(1, 40), nh=st.integers(1, 60), nw=st.integers(1, 60),
       seed=st.integers(0, 2**16))
def test_resize_is_pillows_bilinear_bit_for_bit(h, w, nh, nw, seed):
    img = np.random.default_rng(seed).integers(0, 256, (h, w, 3), dtype=np.uint8)
    want = np.asarray(Image.fromarray(img).resize((nw, nh), Image.BILINEAR))
    assert np.array_equal(resize_bilinear(img, nh, nw), want)


def test_resize_negative_control_opencv_is_not_pillow():
    """The bit-exact check can fail: OpenCV's bilinear (no antialiasing) differs from Pillow's."""
    img = np.random.default_rng(0).integers(0, 256, (48, 64, 3), dtype=np.uint8)
    want = np.asarray(Image.fromarray(img).resize((21, 16), Image.BILINEAR))
    assert not np.array_equal(cv2.resize(img, (21, 16), interpolation=cv2.INTER_LINEAR), want)
    assert np.array_equal(resize_bilinear(img, 16, 21), want)


@settings(max_examples=80, deadline=None)
@given(h=st.integers(8, 3000), w=st.integers(8, 3000), short=st.integers(16, 1024), longest=st.integers(64, 2048))
def test_shortest_edge_size_is_detectron2s(h, w, short, longest):
    assert shortest_edge_size(h, w, short, longest) == T.ResizeShortestEdge.get_output_shape(h, w, short, longest)


# ---------------------------------------------------------------- tiny models, both formats

def _tiny_model(base: str, seed: int = 0):
    torch.manual_seed(seed)
    cfg = tiny_cfg(["MODEL.HYP2FORMER.MINING.MODE", "hierarchy" if "hyp2former" in base else "all_remaining",
                    "MODEL.MASK_FORMER.TEST.OBJECT_MASK_THRESHOLD", "0.3"], base=base)
    model = build_model(cfg).eval()
    return cfg, model


@pytest.fixture(scope="module", params=["mask2former_mnv2", "hyp2former_mnv2"])
def tiny_torchscript(request, tmp_path_factory, tiny_root):
    cfg, model = _tiny_model(f"configs/shapes_ow/{request.param}.yaml")
    folder = tmp_path_factory.mktemp(f"{request.param}_ts")
    spec = export_model(model, cfg, MetadataCatalog.get(cfg.DATASETS.TEST[0]), folder, "torchscript",
                        sizes=[(64, 64), (96, 64)])
    return request.param, model, folder, spec


def _network_diff(backend, net: ExportableNetwork, hw: tuple[int, int]) -> float:
    x = torch.randn((1, 3, *hw), generator=torch.Generator().manual_seed(5))
    with torch.no_grad():
        eager = net(x)
    got = backend.network(x.numpy())
    assert len(got) == len(eager)
    return max(float((torch.as_tensor(g) - e).abs().max()) for g, e in zip(got, eager))


def _check_network(folder: Path, spec: dict, model, perturbed, sizes, unseen) -> None:
    """The export's own check rows at ``sizes``, a size it never saw, and a perturbed model."""
    assert [r["size"] for r in spec["checked"]] == [list(s) for s in sizes]
    for row in spec["checked"]:
        assert max(row["network_max_abs_diff"].values()) < TOL, row
        assert row["postprocess_max_abs_diff"]["panoptic"] == 0, row
    backend = load_backend(folder, spec)
    net = ExportableNetwork(model).eval()
    assert len(spec["network_outputs"]) == (4 if model.hyperbolic is not None else 2)
    for hw in (*sizes, unseen):
        assert _network_diff(backend, net, hw) < TOL, hw
    # Negative control: a perturbed weight in the eager model is seen. (The bias: the decoder's
    # output is layer-normed, so a uniform shift of a weight row would not be.)
    with torch.no_grad():
        perturbed.sem_seg_head.predictor.class_embed.bias[0].add_(0.01)
    assert _network_diff(backend, ExportableNetwork(perturbed).eval(), sizes[0]) > TOL


def test_torchscript_network_equals_eager_at_two_sizes(tiny_torchscript):
    name, model, folder, spec = tiny_torchscript
    perturbed = _tiny_model(f"configs/shapes_ow/{name}.yaml")[1]
    _check_network(folder, spec, model, perturbed, [(64, 64), (96, 64)], (64, 128))


def test_the_inference_rewrites_reach_the_torchscript_export(tiny_root, tmp_path):
    """MODEL.FOLD_NORMS and MODEL.CHANNELS_LAST: the export traces the backbone inference runs, so
    its graph has no batch norm left (the plain model's has), and its network equals the plain
    model's within round-off (random norm statistics, so the folding is not the identity)."""
    from detectron2.layers import FrozenBatchNorm2d

    base = "configs/shapes_ow/hyp2former_mnv2.yaml"
    opts = ["MODEL.HYP2FORMER.MINING.MODE", "hierarchy", "MODEL.MASK_FORMER.TEST.OBJECT_MASK_THRESHOLD", "0.3"]
    torch.manual_seed(0)
    plain = build_model(tiny_cfg(opts, base=base)).eval()
    g = torch.Generator().manual_seed(3)
    with torch.no_grad():
        for m in plain.backbone.modules():
            if isinstance(m, (FrozenBatchNorm2d, torch.nn.BatchNorm2d)):
                m.running_mean.copy_(torch.randn(m.num_features, generator=g))
                m.running_var.copy_(torch.rand(m.num_features, generator=g) + 0.1)
    cfg = tiny_cfg(opts + ["MODEL.FOLD_NORMS", "True", "MODEL.CHANNELS_LAST", "True"], base=base)
    rewritten = build_model(cfg).eval()
    rewritten.load_state_dict(plain.state_dict())
    meta = MetadataCatalog.get(cfg.DATASETS.TEST[0])
    graphs = {}
    for name, model in (("plain", plain), ("rewritten", rewritten)):
        spec = export_model(model, cfg, meta, tmp_path / name, "torchscript", sizes=[(64, 64)])
        graphs[name] = str(torch.jit.load(str(tmp_path / name / spec["files"]["network"])).inlined_graph)
        if name == "rewritten":
            assert _network_diff(load_backend(tmp_path / name, spec), ExportableNetwork(plain).eval(), (64, 96)) < TOL
    assert "batch_norm" in graphs["plain"] and "batch_norm" not in graphs["rewritten"]
    assert rewritten._inference_backbone.folded > 0


def test_export_rejects_sizes_that_are_not_multiples(tiny_root, tmp_path):
    cfg, model = _tiny_model("configs/shapes_ow/mask2former_mnv2.yaml")
    with pytest.raises(ValueError, match="multiples of the size divisibility 32"):
        export_model(model, cfg, MetadataCatalog.get(cfg.DATASETS.TEST[0]), tmp_path, "onnx", sizes=[(70, 64)])
    r = subprocess.run([sys.executable, "tools/export_model.py", "--config-file", "zoo://shapes_ow/mask2former_mnv2",
                        "--output", str(tmp_path / "x"), "--sizes", "70x64"], cwd=REPO, capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 2 and "multiples of the size divisibility" in r.stderr, r.stderr[-2000:]


def test_bfloat16_network_exports_to_torchscript_with_its_casts(tiny_root, tmp_path):
    """MODEL.PRECISION bfloat16: the traced network keeps autocast's casts (its outputs equal the
    eager bfloat16 network's, float32, and differ from the float32 network's), the spec and the
    runtime name the precision, the runtime gives DefaultPredictor's segments; ONNX is refused
    with one line naming the way out."""
    torch.manual_seed(0)
    base = "configs/shapes_ow/hyp2former_mnv2.yaml"
    opts = ["MODEL.HYP2FORMER.MINING.MODE", "hierarchy", "MODEL.MASK_FORMER.TEST.OBJECT_MASK_THRESHOLD", "0.3"]
    fp32 = build_model(tiny_cfg(opts, base=base)).eval()
    cfg = tiny_cfg(opts + ["MODEL.PRECISION", "bfloat16"], base=base)
    bf16 = build_model(cfg).eval()
    bf16.load_state_dict(fp32.state_dict())
    meta = MetadataCatalog.get(cfg.DATASETS.TEST[0])
    spec = export_model(bf16, cfg, meta, tmp_path / "ts", "torchscript", sizes=[(64, 64), (96, 64)])
    assert spec["precision"] == "bfloat16"
    backend = load_backend(tmp_path / "ts", spec)
    x = torch.randn((1, 3, 64, 96), generator=torch.Generator().manual_seed(5))  # a size it never saw
    with torch.no_grad():
        eager, eager32 = ExportableNetwork(bf16)(x), ExportableNetwork(fp32)(x)
    got = backend.network(x.numpy())
    for name, g, e, e32 in zip(spec["network_outputs"], got, eager, eager32):
        assert g.dtype == np.float32, name
        assert float((torch.as_tensor(g) - e).abs().max()) < TOL, name
        if name != "hyp_proxies":  # (the proxies do not depend on the image)
            assert float((torch.as_tensor(g) - e32).abs().max()) > 10 * TOL, name  # it did run in bfloat16
    runtime = PanopticRuntime(tmp_path / "ts")
    assert runtime.precision == "bfloat16"
    predictor = DefaultPredictor(cfg)
    predictor.model = bf16
    files = _images(4)
    assert _compare(predictor, runtime, files) == []
    assert sum(len(runtime(cv2.imread(str(f)))["segments_info"]) for f in files) > 0
    with pytest.raises(ValueError, match="--format torchscript"):
        export_model(bf16, cfg, meta, tmp_path / "onnx", "onnx", sizes=[(64, 64)])
    assert not (tmp_path / "onnx").exists()


# ---------------------------------------------------------------- the zoo models, end to end

DEPLOY_DOC = REPO / "docs" / "DEPLOY.md"
DOC_MODEL = "shapes_ow/hyp2former_mnv2"  # the model docs/DEPLOY.md exports


@pytest.fixture(scope="module")
def deploy_doc(tmp_path_factory) -> Path:
    """Every ``bash`` block of docs/DEPLOY.md, in order, in one shell, from a folder laid out as
    the repository root (its tools, configs and .venv), with ``$DETECTRON2_DATASETS/shapes_ow``
    holding the first 32 ``val_open`` images (byte-identical to the full split's) and
    ``IMG_OR_FOLDER`` a folder of three images; one torch thread per command (``make test`` runs
    files on every core). Returns the folder."""
    work = tmp_path_factory.mktemp("deploy_user")
    for part in ("tools", "configs"):
        (work / part).symlink_to(REPO / part)
    (work / ".venv").symlink_to(Path(sys.executable).parent.parent)
    meta = MetadataCatalog.get(subset_dataset("val_open"))
    DatasetCatalog.get(subset_dataset("val_open"))  # generated on first use
    data = work / "data" / "shapes_ow"
    for src, dst in ((meta.image_root, "images/val_open"), (meta.panoptic_root, "panoptic/val_open")):
        shutil.copytree(src, data / dst)
    (data / "annotations").mkdir()
    shutil.copy(meta.panoptic_json, data / "annotations" / "panoptic_val_open.json")
    images = work / "some_images"
    images.mkdir()
    for f in sorted(Path(meta.image_root).glob("*.png"))[:3]:
        shutil.copy(f, images)
    blocks = re.findall(r"^```bash\n(.*?)^```", DEPLOY_DOC.read_text(), flags=re.S | re.M)
    assert len(blocks) >= 2, "docs/DEPLOY.md lost its commands"
    script = "".join(blocks).replace("IMG_OR_FOLDER", str(images))
    env = dict(os.environ, DETECTRON2_DATASETS=str(work / "data"), OMP_NUM_THREADS="1",
               PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}")
    r = subprocess.run(["bash", "-euo", "pipefail", "-c", script], cwd=work, env=env, capture_output=True,
                       text=True, timeout=1200)
    assert r.returncode == 0, f"docs/DEPLOY.md's commands failed:\n{r.stdout[-2000:]}\n{r.stderr[-3000:]}"
    return work


def test_the_documented_deploy_chain_scores_the_runtime_as_the_eager_model(deploy_doc):
    """docs/DEPLOY.md as written: export, the runtime with the dataset's image ids, the evaluator
    and the page. The evaluator's PQ totals equal the eager model's report on the same 32 images
    (stored beside the zoo weights, ``regression.json``) within the export's 1e-3."""
    out = deploy_doc / "out"
    assert len(list((out / "panoptic").glob("*.png"))) == 3 and len(list((out / "drawn").glob("*.png"))) == 3
    preds = json.loads((out / "val_open" / "predictions.json").read_text())["annotations"]
    gt = json.loads((deploy_doc / "data/shapes_ow/annotations/panoptic_val_open.json").read_text())
    by_file = {Path(i["file_name"]).stem: i["id"] for i in gt["images"]}
    assert sorted(a["image_id"] for a in preds) == sorted(by_file.values())  # the dataset's ids, all of them
    assert all(a["image_id"] == by_file[Path(a["file_name"]).stem] for a in preds)
    report = json.loads((out / "val_open" / "report.json").read_text())["percent"]
    cfg = model_zoo.get_config(DOC_MODEL)
    stored = stored_reports(DOC_MODEL)["reports"][
        f"val_open/{cfg.MODEL.HYP2FORMER.MINING.MODE}"]
    assert stored["images"] == len(preds) == 32
    keys = [k for k in ("PQ_all", "PQ_known", "PQ_known_th", "PQ_known_st", "PQ_unk") if k in stored["percent"]]
    assert "PQ_unk" in keys
    for k in keys:
        assert report[k] == pytest.approx(stored["percent"][k], abs=1e-3), k
    page = json.loads((out / "val_open" / "page" / "page.json").read_text())
    assert len(page["rows"]) == 32 and (out / "val_open" / "page" / "index.html").is_file()


def test_predictions_named_by_file_stem_are_refused_with_the_option_that_fixes_them(deploy_doc, tmp_path):
    """The runtime without --gt-json names images by file stem: the evaluator does not pair them
    with the GT's images by name, it says what happened and names --gt-json."""
    from hyp2former_eval.files import PanopticFilesError
    from hyp2former_eval.score import score_files

    out = deploy_doc / "out" / "val_open"
    data = json.loads((out / "predictions.json").read_text())
    for a in data["annotations"]:
        a["image_id"] = Path(a["file_name"]).stem
    stems = tmp_path / "stems.json"
    stems.write_text(json.dumps(data))
    gt = deploy_doc / "data/shapes_ow/annotations/panoptic_val_open.json"
    with pytest.raises(PanopticFilesError) as e:
        score_files(gt, deploy_doc / "data/shapes_ow/panoptic/val_open", stems, out / "panoptic", workers=0)
    assert "--gt-json" in str(e.value) and "name GT images by file" in str(e.value)


@pytest.fixture(scope="module")
def zoo_exports(deploy_doc, tmp_path_factory):
    """Both zoo models exported once to ONNX with the documented command (the one docs/DEPLOY.md
    exports, by its own block)."""
    out = {DOC_MODEL: deploy_doc / "output" / "export" / "hyp2former_mnv2"}
    for name in MODELS:
        if name in out:
            continue
        folder = tmp_path_factory.mktemp(name.replace("/", "_"))
        r = subprocess.run([sys.executable, "-W", "ignore", "tools/export_model.py", "--config-file", f"zoo://{name}",
                            "--format", "onnx", "--output", str(folder), "--sizes", *ZOO_SIZES], cwd=REPO,
                           capture_output=True, text=True, timeout=900)
        assert r.returncode == 0, r.stderr[-3000:]
        out[name] = folder
    return out


@pytest.mark.parametrize("name", MODELS)
def test_onnx_network_equals_eager_at_two_sizes(zoo_exports, name):
    folder = zoo_exports[name]
    spec = json.loads((folder / "runtime.json").read_text())
    _check_network(folder, spec, model_zoo.get(name), model_zoo.get(name), [(128, 128), (96, 160)], (160, 224))
    for f in spec["files"].values():
        m = onnx.load(str(folder / f))
        onnx.checker.check_model(m, full_check=True)
        assert max(o.version for o in m.opset_import if o.domain in ("", "ai.onnx")) >= 17
    assert OPSET >= 17


def _images(n: int = 32) -> list[Path]:
    recs = DatasetCatalog.get(subset_dataset("val_open"))[:n]
    return [Path(r["file_name"]) for r in recs] + COCO_PHOTOS


def _compare(predictor, runtime, files) -> list[str]:
    """Differences between the runtime's and the predictor's panoptic results, one line each."""
    problems = []
    for f in files:
        img = cv2.imread(str(f))
        pan, infos = predictor(img)["panoptic_seg"]
        got = runtime(img)
        a = [tuple(s[k] for k in SEGMENT_KEYS) for s in infos]
        b = [tuple(s[k] for k in SEGMENT_KEYS) for s in got["segments_info"]]
        if a != b:
            problems.append(f"{f.name}: segments {a} vs {b}")
            continue
        unknown_id = runtime.unknown_id
        if [s["category_id"] == unknown_id for s in infos] != [s["unknown"] for s in got["segments_info"]]:
            problems.append(f"{f.name}: unknown flags differ")
        if any(abs(s["score"] - t["score"]) > 1e-4 for s, t in zip(infos, got["segments_info"])):
            problems.append(f"{f.name}: scores differ")
        share = float((pan.numpy() != got["panoptic_seg"]).mean())
        if share > PIXEL_TOL:
            problems.append(f"{f.name}: {share:.2e} of the pixels differ")
    return problems


@pytest.mark.parametrize("name", MODELS)
def test_runtime_equals_default_predictor(zoo_exports, name):
    """32 shapes_ow val_open images (unknowns included) and the two real COCO photos (resized by
    the runtime's own NumPy resize)."""
    files = _images()
    runtime = PanopticRuntime(zoo_exports[name])
    cfg = model_zoo.get_config(name)
    predictor = DefaultPredictor(cfg)
    assert _compare(predictor, runtime, files) == []
    assert any(s["unknown"] for f in files[:32] for s in runtime(cv2.imread(str(f)))["segments_info"])
    # Negative control: perturb one weight of the eager model.
    with torch.no_grad():
        predictor.model.sem_seg_head.predictor.class_embed.bias[0].add_(3.0)
    assert _compare(predictor, runtime, files) != []


def _score(preds: tuple[Path, Path], meta, work: Path, open_world: bool) -> dict:
    """The open-set report (percent) of prediction files (``runtime_predictions``' JSON and PNG folder)."""
    from hyp2former_eval.score import evaluate_files

    gt = open_world_gt(meta, work / "gt.json") if open_world else meta.panoptic_json
    return evaluate_files(gt, meta.panoptic_root, *preds, unknown="unknown" if open_world else None, workers=0,
                          subset=False)["percent"]


def _perturbed_copy(folder: Path, out: Path) -> Path:
    """The export with one weight of the ONNX network changed."""
    out.mkdir()
    m = onnx.load(str(folder / "network.onnx"))
    named = [t for t in m.graph.initializer if "class_embed" in t.name and "bias" in t.name]
    assert len(named) == 1, [t.name for t in m.graph.initializer if "class" in t.name]
    init = named[0]
    arr = onnx.numpy_helper.to_array(init).copy()
    arr[0] += 3.0  # the first known class
    init.CopyFrom(onnx.numpy_helper.from_array(arr, init.name))
    onnx.save(m, str(out / "network.onnx"))
    for f in ("postprocess.onnx", "runtime.json"):
        (out / f).write_bytes((folder / f).read_bytes())
    return out


@pytest.mark.parametrize("name", MODELS)
def test_exported_pq_equals_eager_pq(zoo_exports, tmp_path, name):
    """Through the evaluator, on the first 32 images of val_closed and val_open (the regression
    gate's subsets; docs/DEPLOY.md records the full splits)."""
    from test_zoo_user_paths import _score_predictor

    cfg = model_zoo.get_config(name)
    predictor = DefaultPredictor(cfg)
    open_world = cfg.MODEL.HYP2FORMER.MINING.MODE != "closed"
    for split in ("val_closed", "val_open"):
        ds = subset_dataset(split)
        meta = MetadataCatalog.get(ds)
        eager = _score_predictor(predictor, ds, tmp_path / f"eager_{split}", open_world)
        exported = _score(runtime_predictions(zoo_exports[name], ds, tmp_path / f"rt_{split}"), meta, tmp_path,
                          open_world)
        keys = [k for k in ("PQ", "PQ_known", "PQ_known_th", "PQ_known_st", "PQ_unk", "PQ_all") if k in eager]
        assert "PQ_known" in keys and (split == "val_closed" or not open_world or "PQ_unk" in keys), keys
        for key in keys:
            # PQ points: the exported graph's float round-off (and the eager model's on another
            # thread count) can flip a pixel whose mask logit sits at the threshold (seen: 2e-5 on
            # 32 images, 3e-4 on the 200 of val_closed); a wrong graph moves PQ by points.
            assert exported[key] == pytest.approx(eager[key], abs=1e-3), (split, key)
    # Negative control: the same run on an export with one perturbed weight.
    bad = _perturbed_copy(zoo_exports[name], tmp_path / "perturbed")
    ds = subset_dataset("val_open")
    worse = _score(runtime_predictions(bad, ds, tmp_path / "rt_bad"), MetadataCatalog.get(ds), tmp_path, open_world)
    assert any(abs(worse[k] - exported[k]) > 0.1 for k in keys)


BLOCKER = """
import sys
class _Block:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in {"detectron2", "torch", "torchvision", "hyp2former", "fvcore", "PIL"}:
            raise ImportError(f"{name} is blocked in this test")
        return None
sys.meta_path.insert(0, _Block())
"""


def test_runtime_runs_without_detectron2_torch_or_the_training_code(zoo_exports, tmp_path):
    name = "shapes_ow/hyp2former_mnv2"
    files = [str(p) for p in _images(3)[:3]] + [str(COCO_PHOTOS[0])]
    script = BLOCKER + f"""
try:
    import detectron2
except ImportError:
    pass
else:
    raise SystemExit("detectron2 imported")
from hyp2former_runtime.__main__ import main
raise SystemExit(main({[str(zoo_exports[name]), *files, "--output", str(tmp_path / "rt"), "--draw"]!r}))
"""
    # what docs/DEPLOY.md says the command needs: the two folders (and NumPy, OpenCV, ONNX Runtime)
    alone = tmp_path / "deploy_path"
    alone.mkdir()
    for pkg in ("hyp2former_runtime", "hyp2former_eval"):
        shutil.copytree(REPO / pkg, alone / pkg, ignore=shutil.ignore_patterns("__pycache__"))
    r = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, capture_output=True, text=True, timeout=600,
                       env={"PYTHONPATH": str(alone), "PATH": "/usr/bin:/bin"})
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    preds = json.loads((tmp_path / "rt" / "predictions.json").read_text())["annotations"]
    assert len(preds) == 4 and len(list((tmp_path / "rt" / "drawn").glob("*.png"))) == 4
    # The same answers as in this process (where torch is loaded).
    runtime = PanopticRuntime(zoo_exports[name])
    to_dataset = runtime.dataset_ids()
    for f, a in zip(files, preds):
        want = runtime(cv2.imread(f))
        assert [s["id"] for s in a["segments_info"]] == [s["id"] for s in want["segments_info"]]
        assert [s["category_id"] for s in a["segments_info"]] == [to_dataset[s["category_id"]]
                                                                  for s in want["segments_info"]]
        png = cv2.imread(str(tmp_path / "rt" / "panoptic" / f"{Path(f).stem}.png"))[..., ::-1].astype(np.int64)
        assert np.array_equal(png[..., 0] + 256 * png[..., 1] + 65536 * png[..., 2], want["panoptic_seg"])
    # Negative control: with onnxruntime blocked too, it fails and says what to install.
    blocked = BLOCKER.replace('"PIL"}', '"PIL", "onnxruntime"}') + f"""
from hyp2former_runtime import PanopticRuntime
PanopticRuntime({str(zoo_exports[name])!r})
"""
    r = subprocess.run([sys.executable, "-c", blocked], cwd=tmp_path, capture_output=True, text=True, timeout=300,
                       env={"PYTHONPATH": str(alone), "PATH": "/usr/bin:/bin"})
    assert r.returncode != 0 and "pip install onnxruntime" in r.stderr


@pytest.mark.parametrize("fmt", ["torchscript", "onnx"])
def test_the_dense_anomaly_map_is_exported_and_returned_by_the_runtime(tiny_root, zoo_exports, tmp_path, fmt):
    """A dense MINING.ANOMALY_MAP (``dense`` in TorchScript on a tiny model, then every other map
    through the runtime beside the same network; the default ``hierarchy`` in ONNX on the zoo
    model; every map's ONNX graph: ``tests/test_anomaly_maps.py``): the post-processing graph
    gains an ``anomaly`` output equal to the eager map at every checked size, ``runtime.json``
    names the map, the runtime returns it and writes it for the file evaluator; the ``segment``
    map, which has no fixed-shape form, is refused at export.

    The ONNX export also carries the mining extensions, mask quality and the ``leaf_distance``
    known rejection (``tests/test_mining_extensions.py`` exports the ``entropy`` rejection to
    TorchScript): ``runtime.json`` records them and the panoptic output equals the eager model's.
    It reuses the network graph of docs/DEPLOY.md's export of the same weights
    (``--network-from``: an ONNX network takes a minute and a half here), which is copied as it
    is; a network of other weights, or of the other format, is refused before anything is written."""
    from hyp2former.experiments.defaults import ANOMALY_MAP

    torch.manual_seed(0)
    kind = "dense" if fmt == "torchscript" else ANOMALY_MAP
    extensions = (["MODEL.HYP2FORMER.MINING.MASK_QUALITY.POWER", "1.0",
                   "MODEL.HYP2FORMER.MINING.MASK_QUALITY.MIN_SCORE", "0.05",
                   "MODEL.HYP2FORMER.MINING.KNOWN_REJECTION.MEASURE", "leaf_distance",
                   "MODEL.HYP2FORMER.MINING.KNOWN_REJECTION.THRESHOLD", "0.5"] if fmt == "onnx" else [])
    opts = ["MODEL.HYP2FORMER.MINING.MODE", "hierarchy", "MODEL.MASK_FORMER.TEST.OBJECT_MASK_THRESHOLD", "0.3",
            "MODEL.HYP2FORMER.MINING.ANOMALY_MAP", kind, *extensions]
    if fmt == "onnx":
        cfg = model_zoo.load_config(f"zoo://{DOC_MODEL}", opts)
        model = build_model(cfg).eval()
        model_zoo.load_checkpoint(model, cfg.MODEL.WEIGHTS)
        reused = zoo_exports[DOC_MODEL]
        sizes = [(128, 128), (96, 160)]
    else:
        cfg = tiny_cfg(opts, base="configs/shapes_ow/hyp2former_mnv2.yaml")
        model = build_model(cfg).eval()
        reused, sizes = None, [(64, 64), (96, 64)]
    meta = MetadataCatalog.get(cfg.DATASETS.TEST[0])
    spec = export_model(model, cfg, meta, tmp_path / "exp", fmt, sizes=sizes, network_from=reused)
    assert spec["postprocess_outputs"][-1] == "anomaly" and spec["anomaly_map"] == kind
    if reused is not None:
        assert (tmp_path / "exp" / "network.onnx").read_bytes() == (reused / "network.onnx").read_bytes()
        assert all(max(row["network_max_abs_diff"].values()) < 1e-4 for row in spec["checked"])
    else:
        _check_reuse_is_refused(cfg, meta, tmp_path, tmp_path / "exp", zoo_exports[DOC_MODEL])
    if extensions:
        assert spec["mining"]["mask_quality"] == {"power": 1.0, "min_score": 0.05}
        assert spec["mining"]["known_rejection"] == {"measure": "leaf_distance", "threshold": 0.5}
    for row in spec["checked"]:
        assert row["postprocess_max_abs_diff"]["anomaly"] < 1e-5 and row["postprocess_max_abs_diff"]["panoptic"] == 0
    image = cv2.imread(str(_images()[0]))
    result = PanopticRuntime(tmp_path / "exp")(image)
    amap = result["anomaly_map"]
    assert amap.shape == image.shape[:2] and amap.dtype == np.float32 and 0 <= amap.min() <= amap.max() <= 1
    from hyp2former_runtime.predict_cli import main as runtime_main

    assert runtime_main([str(tmp_path / "exp"), str(_images()[0]), "--output", str(tmp_path / "rt")]) == 0
    from hyp2former_eval.files import read_anomaly_png

    written = read_anomaly_png(tmp_path / "rt" / "anomaly" / f"{_images()[0].stem}.png")
    assert np.array_equal(written, amap.astype(np.float16).astype(np.float64))  # float16, the metrics' precision
    if fmt == "torchscript":  # the SegmentMeIfYouCan submission (one format suffices: it writes the runtime's map)
        _check_smiyc_submission(tmp_path, tmp_path / "exp", image, amap)
        _check_every_map_in_the_runtime(model, tmp_path / "exp", image)
    segment = tiny_cfg(["MODEL.HYP2FORMER.MINING.MODE", "hierarchy", "MODEL.HYP2FORMER.MINING.ANOMALY_MAP", "segment"],
                       base="configs/shapes_ow/hyp2former_mnv2.yaml")
    with pytest.raises(ValueError, match="dense anomaly maps only"):
        export_model(build_model(segment).eval(), segment, meta, tmp_path / "seg", fmt, sizes=[(64, 64)])


def _check_reuse_is_refused(cfg, meta, tmp_path: Path, export: Path, onnx_export: Path) -> None:
    """``network_from`` refuses, before writing anything, the network of other weights (a tiny
    model of another seed) and an export of the other format."""
    torch.manual_seed(1)
    other = build_model(cfg).eval()
    with pytest.raises(ValueError, match="not this model's"):
        export_model(other, cfg, meta, tmp_path / "other", "torchscript", sizes=[(64, 64)], network_from=export)
    with pytest.raises(ValueError, match="that export is onnx float32, this one torchscript float32"):
        export_model(other, cfg, meta, tmp_path / "other", "torchscript", sizes=[(64, 64)], network_from=onnx_export)
    assert not (tmp_path / "other").exists()


def _check_every_map_in_the_runtime(model, export: Path, image: np.ndarray) -> None:
    """Every other dense map through ``PanopticRuntime``: beside the same network file, the
    post-processing graph traced again with that map (``runtime.json`` naming it); the runtime's
    map equals the eager pipeline's on the runtime's own prepared input."""
    import shutil

    from hyp2former.export.exporter import trace_postprocess
    from hyp2former.export.modules import ExportableNetwork, ExportablePostprocess
    from hyp2former.modeling.postprocess.anomaly import DENSE_MAPS
    from hyp2former_runtime.preprocess import prepare

    spec = json.loads((export / "runtime.json").read_text())
    x = prepare(image, spec["input"])
    net = ExportableNetwork(model)
    with torch.no_grad():
        outs = net(torch.from_numpy(x.image))
        distances = model.hyperbolic.distances(outs[2], outs[3])
    first = model.postprocess.anomaly_map_kind
    try:
        for kind in [m for m in DENSE_MAPS if m != first]:
            model.postprocess.anomaly_map_kind = kind
            folder = export.parent / f"{export.name}_{kind}"
            shutil.copytree(export, folder)
            hw = tuple(x.image.shape[-2:])
            trace_postprocess(ExportablePostprocess(model), outs, hw).save(str(folder / spec["files"]["postprocess"]))
            with torch.no_grad():
                (res,) = model.postprocess(outs[0], outs[1], distances, hw, [x.image_hw], [x.out_hw])
            (folder / "runtime.json").write_text(json.dumps(dict(spec, anomaly_map=kind)))
            got = PanopticRuntime(folder)(image)["anomaly_map"]
            assert got.shape == image.shape[:2] and np.abs(got - res["anomaly_map"].numpy()).max() < 1e-5, kind
    finally:
        model.postprocess.anomaly_map_kind = first


def _check_smiyc_submission(tmp_path: Path, export: Path, image: np.ndarray, amap: np.ndarray) -> None:
    """Lost&Found's layout (leftImg8bit/test/<scene>/<frame>_leftImg8bit.png): --recursive reads it,
    each frame becomes anomaly_p/<method>/<dataset>/<frame id>.hdf5 holding ``value``, the map as
    float16, gzip-compressed, as the benchmark's Evaluation.save_output writes it; two images of
    one frame id are refused (exit 2) before any is written."""
    import h5py

    from hyp2former_runtime.predict_cli import main as runtime_main

    frames = ["04_Maurener_Weg_8_000000_000030", "13_Elly_Beinhorn_Str_000001_000080"]
    for fid in frames:
        scene = fid.rsplit("_", 2)[0]
        (tmp_path / "laf" / "leftImg8bit" / "test" / scene).mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(tmp_path / "laf" / "leftImg8bit" / "test" / scene / f"{fid}_leftImg8bit.png"), image)
    out = tmp_path / "sub"
    assert runtime_main([str(export), str(tmp_path / "laf"), "--recursive", "--output", str(out), "--smiyc",
                         "LostAndFound-test", "--method", "Hyp2Former"]) == 0
    for fid in frames:
        with h5py.File(out / "anomaly_p" / "Hyp2Former" / "LostAndFound-test" / f"{fid}.hdf5", "r") as f:
            value = f["value"]
            assert value.dtype == np.float16 and value.compression == "gzip" and value.compression_opts == 9
            assert np.array_equal(value[:], amap.astype(np.float16))
    (tmp_path / "laf" / "leftImg8bit" / "test" / "x").mkdir()
    cv2.imwrite(str(tmp_path / "laf" / "leftImg8bit" / "test" / "x" / f"{frames[0]}.png"), image)
    assert runtime_main([str(export), str(tmp_path / "laf"), "--recursive", "--output", str(out / "2"), "--smiyc",
                         "LostAndFound-test"]) == 2
