"""Hashes of the zoo models' inference outputs for every mining mode, K scope and extension: the
record that holds the post-processing pipeline to exactly the answers it gives
(``tests/test_postprocess_hashes.py``).

    python tests/postprocess_hashes.py [--write]   # prints the hashes; --write stores them

Each case is a zoo model with a mining setting; its hash covers, image by image, the panoptic map
(its bytes), ``segments_info`` (every field, floats by ``repr``) and, where the case turns them
on, the semantic and instance outputs and the mining diagnostics' candidates. The images are
``shapes_ow`` ``val_closed`` and ``val_open`` (every image) and three 512 x 1024 mosaics of
``val_open`` tiles, on which the segment cap takes its low-resolution route.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import sys
from pathlib import Path

import torch

REPO = Path(__file__).resolve().parent.parent
STORE = REPO / "tests" / "data" / "postprocess_hashes.json"
os.environ.setdefault("DETECTRON2_DATASETS", str(REPO / "datasets"))

BASELINE, HYP2FORMER = "shapes_ow/mask2former_mnv2", "shapes_ow/hyp2former_mnv2"
SPLITS = ("shapes_ow_val_closed", "shapes_ow_val_open")
MOSAICS = 3  # 512 x 1024 mosaics of 4 x 8 val_open tiles
KR_ENTROPY = {"KNOWN_REJECTION.MEASURE": "entropy", "KNOWN_REJECTION.THRESHOLD": 0.3}
KR_LEAF = {"KNOWN_REJECTION.MEASURE": "leaf_distance", "KNOWN_REJECTION.THRESHOLD": 0.4179}
MQ = {"MASK_QUALITY.POWER": 1.0, "MASK_QUALITY.MIN_SCORE": 0.1}
ALL_OUTPUTS = {"_outputs": True}  # semantic and instance outputs too

# name -> (model, mode, top_k, scope, mining_opts, on the mosaics)
CASES: dict[str, tuple[str, str, int | None, str | None, dict, bool]] = {
    "baseline/closed": (BASELINE, "closed", None, None, {}, False),
    "baseline/all_remaining": (BASELINE, "all_remaining", None, None, {}, True),
    "baseline/all_remaining+kr_entropy": (BASELINE, "all_remaining", None, None, KR_ENTROPY, False),
    "baseline/all_remaining+mq": (BASELINE, "all_remaining", None, None, MQ, False),
    "baseline/all_remaining+outputs": (BASELINE, "all_remaining", None, None, ALL_OUTPUTS, False),
    "hyp2former/closed": (HYP2FORMER, "closed", None, None, {}, True),
    "hyp2former/all_remaining": (HYP2FORMER, "all_remaining", None, None, {}, False),
    "hyp2former/hierarchy_segments_k6": (HYP2FORMER, "hierarchy", 6, "segments", {}, True),
    "hyp2former/hierarchy_segments_k2": (HYP2FORMER, "hierarchy", 2, "segments", {}, True),
    "hyp2former/hierarchy_queries_k6": (HYP2FORMER, "hierarchy", 6, "queries", {}, True),
    "hyp2former/hierarchy_queries_k2": (HYP2FORMER, "hierarchy", 2, "queries", {}, True),
    "hyp2former/hierarchy_queries_k10": (HYP2FORMER, "hierarchy", 10, "queries", {}, False),
    "hyp2former/hierarchy_segments+kr_leaf": (HYP2FORMER, "hierarchy", 6, "segments", KR_LEAF, False),
    "hyp2former/hierarchy_queries+kr_leaf": (HYP2FORMER, "hierarchy", 6, "queries", KR_LEAF, False),
    "hyp2former/hierarchy_segments+mq": (HYP2FORMER, "hierarchy", 6, "segments", MQ, False),
    "hyp2former/hierarchy_queries+mq": (HYP2FORMER, "hierarchy", 6, "queries", MQ, False),
    "hyp2former/hierarchy_segments+kr_entropy+mq": (HYP2FORMER, "hierarchy", 6, "segments", {**KR_ENTROPY, **MQ},
                                                    True),
    "hyp2former/hierarchy_segments+outputs": (HYP2FORMER, "hierarchy", 6, "segments", ALL_OUTPUTS, False),
    "hyp2former/hierarchy_queries+outputs": (HYP2FORMER, "hierarchy", 6, "queries", ALL_OUTPUTS, False),
    "hyp2former/hierarchy_segments+diagnostics": (HYP2FORMER, "hierarchy", 6, "segments", {"_diagnostics": True},
                                                  False),
    "hyp2former/all_remaining+kr_leaf": (HYP2FORMER, "all_remaining", None, None, KR_LEAF, False),
}


def platform_key() -> dict:
    """What the hashes depend on besides the code: torch's version and the CPU kernels it picks
    (float results of vectorised kernels differ between instruction sets)."""
    return {"torch": torch.__version__.split("+")[0], "cpu_capability": torch.backends.cpu.get_cpu_capability()}


def _update(h, value) -> None:
    if isinstance(value, torch.Tensor):
        t = value.detach().cpu().contiguous()
        h.update(f"{t.dtype}{tuple(t.shape)}".encode())
        h.update(t.numpy().tobytes())
    else:
        h.update(json.dumps(value, sort_keys=True, default=repr).encode())


def hash_result(h, res: dict) -> None:
    """Feed one image's inference result into ``h``."""
    pan, info = res["panoptic_seg"]
    _update(h, pan)
    _update(h, [{k: (repr(v) if isinstance(v, float) else v) for k, v in sorted(s.items())} for s in info])
    if "sem_seg" in res:
        _update(h, res["sem_seg"])
    if "instances" in res:
        inst = res["instances"]
        for field in ("pred_masks", "scores", "pred_classes"):
            _update(h, getattr(inst, field))
        _update(h, inst.pred_boxes.tensor)
    if "mining_candidates" in res:
        c = res["mining_candidates"]
        for field in ("queries", "masks", "s", "consistent"):
            if c[field] is not None:
                _update(h, c[field])


def build_case(name: str, dataset: str):
    """The model of case ``name`` (weights loaded, eval mode) and its config."""
    from detectron2.modeling import build_model

    from hyp2former import model_zoo
    from hyp2former.experiments import protocol

    model, mode, top_k, scope, opts, _ = CASES[name]
    mining = {k: v for k, v in opts.items() if not k.startswith("_")}
    cfg = protocol._configure(protocol.model_config(model), mode, dataset, top_k, scope, None,
                              bool(opts.get("_diagnostics")), None, mining)
    cfg.defrost()
    if opts.get("_outputs"):
        cfg.MODEL.MASK_FORMER.TEST.SEMANTIC_ON = True
        cfg.MODEL.MASK_FORMER.TEST.INSTANCE_ON = True
    cfg.freeze()
    net = build_model(cfg)
    model_zoo.load_checkpoint(net, cfg.MODEL.WEIGHTS)
    return net.eval(), cfg


def mosaics(cfg) -> list[dict]:
    """Three 512 x 1024 inputs, each 4 x 8 ``val_open`` images at their own 128 px."""
    from detectron2.data import DatasetCatalog
    from detectron2.data.detection_utils import read_image

    recs = DatasetCatalog.get("shapes_ow_val_open")
    out = []
    for m in range(MOSAICS):
        tiles = [torch.as_tensor(read_image(r["file_name"], format=cfg.INPUT.FORMAT).copy()).permute(2, 0, 1)
                 for r in recs[32 * m: 32 * (m + 1)]]
        rows = [torch.cat(tiles[i:i + 8], 2) for i in range(0, 32, 8)]
        out.append({"image": torch.cat(rows, 1), "height": 512, "width": 1024})
    return out


def runner(net, memo: dict):
    """``batched_inputs -> results`` of ``net`` with the network's outputs memoised in ``memo``."""
    from hyp2former.experiments.forward_memo import MemoizedModel

    return MemoizedModel(net, memo)


def compute(names=None, log=print) -> dict[str, dict[str, str]]:
    """``{case: {split: sha256}}`` of the cases ``names`` (default: all)."""
    import hyp2former.quiet  # noqa: F401

    from detectron2.data import DatasetCatalog

    import hyp2former

    out: dict[str, dict[str, str]] = {}
    memos: dict[tuple, dict] = {}
    inputs: dict[str, list[dict]] = {}
    for name in names or CASES:
        model = CASES[name][0]
        out[name] = {}
        for split in SPLITS + (("mosaic",) if CASES[name][5] else ()):
            net, cfg = build_case(name, split if split != "mosaic" else SPLITS[1])
            if split not in inputs:
                if split == "mosaic":
                    inputs[split] = mosaics(cfg)
                else:
                    mapper = hyp2former.build_mapper(cfg, False)
                    inputs[split] = [mapper(r) for r in DatasetCatalog.get(split)]
            run = runner(net, memos.setdefault((model, split), {}))
            h = hashlib.sha256()
            with torch.inference_mode():
                for i, inp in enumerate(inputs[split]):
                    if split == "mosaic":
                        inp = {**inp, "file_name": f"mosaic{i}"}
                    hash_result(h, run([inp])[0])
            out[name][split] = h.hexdigest()
            log(f"{name} {split}: {out[name][split][:16]}")
    return out


def check_recorded(prefix: str) -> None:
    """Recompute the cases whose name starts with ``prefix`` and compare them with the record
    (skipped, naming both, on a machine whose CPU kernels differ from the recording one's)."""
    import pytest

    stored = json.loads(STORE.read_text())
    if stored["platform"] != platform_key():
        pytest.skip(f"hashes recorded on {stored['platform']}, this machine is {platform_key()}: float results "
                    "of the network differ between CPU kernels (tests/postprocess_hashes.py --write records them)")
    assert set(stored["hashes"]) == set(CASES)
    names = [n for n in CASES if n.startswith(prefix)]
    assert names, prefix
    got = compute(names, log=lambda *_: None)
    wrong = {(case, split) for case in names for split, h in stored["hashes"][case].items()
             if got[case].get(split) != h}
    assert not wrong, sorted(wrong)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write", action="store_true", help=f"store the hashes in {STORE.relative_to(REPO)}")
    ap.add_argument("--cases", default="", help="comma-separated case names (default: all)")
    ap.add_argument("--threads", type=int, default=1,
                    help="torch threads (default 1, as the test suite runs: the network's float results, and so "
                         "the hashes, depend on the thread count)")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    hashes = compute([c for c in args.cases.split(",") if c] or None)
    if args.write:
        STORE.write_text(json.dumps({"platform": platform_key(), "threads": args.threads,
                                     "images": {s: "every image" for s in SPLITS} | {"mosaic": MOSAICS},
                                     "hashes": hashes}, indent=1, sort_keys=True) + "\n")
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(REPO / "tests"))
    raise SystemExit(main())
