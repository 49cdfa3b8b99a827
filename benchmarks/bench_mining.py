#!/usr/bin/env python
"""Unknown-mining cost: the hook alone, and end-to-end inference with and without it.

    python benchmarks/bench_mining.py [--reps 50] [--e2e-reps 7] [--json PATH]

1. ``mining``: distances of Q = 100 query embeddings (D = 256) to the COCO H4 proxies (133
   classes) plus the hierarchy scores and top-K, per image (batch 1), median of ``--reps``.
2. ``e2e``: one model (the same weights), inference on the same image with ``closed`` and
   with ``hierarchy`` mining, alternating, median of ``--e2e-reps``; ratio hierarchy / closed.
   The difference includes the mask competition over the extra (unknown) segments.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import torch
from detectron2.modeling import build_model

import hyp2former
from benchmarks_common import register_coco133, write_json
from hyp2former.data.coco_openworld import coco_categories
from hyp2former.hyperbolic import HierarchicalProxies, load_hierarchy, lorentz
from hyp2former.modeling.unknown_mining import ClosedWorld, HierarchyMining

REPO = Path(__file__).resolve().parent.parent


def bench_hook(reps: int, q: int = 100, dim: int = 256) -> dict:
    cats = coco_categories()
    h = load_hierarchy("coco_panoptic_h4.yaml", [c["name"] for c in cats], [c["name"] for c in cats if c["isthing"]])
    proxies = HierarchicalProxies(h, dim)(0.1).detach()
    hook = HierarchyMining(h, len(cats) + 1, [2, 4, 2], [2, 3, 3, 0.5], beta=4.0, top_k=10)
    emb = lorentz.exp_map0(torch.randn(1, q, dim) * 0.1, 0.1)
    logits = torch.randn(1, q, len(cats) + 1)
    known = torch.zeros(1, q, dtype=torch.bool)
    times = []
    for i in range(reps + 5):
        t0 = time.perf_counter()
        d = lorentz.pairwise_dist(emb, proxies, 0.1)
        hook(logits, known, d)
        if i >= 5:
            times.append(time.perf_counter() - t0)
    ms = round(1e3 * statistics.median(times), 4)
    return {"name": "mining_hook_Q100_coco133", "proxies": h.num_nodes, "median_ms": ms}


E2E = {
    # The zoo model's trained weights on a real val_open image: closed mode keeps its known
    # segments, hierarchy mode adds the mined ones (random weights would keep nothing in closed
    # mode and make the mask competition look free).
    "shapes_128_zoo": ("zoo://shapes_ow/hyp2former_mnv2", [], 128),
    # No trained R50 exists here: random weights (closed mode then keeps almost no query).
    "r50_coco133_512": ("configs/coco/hyp2former_R50_ow.yaml", ["MODEL.WEIGHTS", ""], 512),
}


def bench_e2e(name: str, reps: int) -> dict:
    cfg_file, opts, side = E2E[name]
    extra = ["MODEL.DEVICE", "cpu", "MODEL.HYP2FORMER.MINING.MODE", "hierarchy", "INPUT.MIN_SIZE_TEST", str(side)]
    if name.startswith("r50"):
        extra += ["MODEL.SEM_SEG_HEAD.NUM_CLASSES", "133", "MODEL.HYP2FORMER.HIERARCHY", "coco_panoptic_h4.yaml",
                  "DATASETS.TRAIN", f"('{register_coco133()}',)", "DATASETS.TEST", "()",
                  "MODEL.HYP2FORMER.MINING.BETA", "4.0"]
    cfg_path = cfg_file if cfg_file.startswith("zoo://") else str(REPO / cfg_file)
    cfg = hyp2former.load_config(cfg_path, opts + extra)
    if name.startswith("r50"):
        from detectron2.data import MetadataCatalog

        MetadataCatalog.get(cfg.DATASETS.TRAIN[0]).set(unknown_contiguous_id=134)
    torch.manual_seed(0)
    model = build_model(cfg).eval()
    hyp2former.model_zoo.load_checkpoint(model, cfg.MODEL.WEIGHTS)
    hier = model.inference_hook
    closed = ClosedWorld()
    image = {"image": torch.randint(0, 255, (3, side, side), dtype=torch.uint8)}
    if cfg_file.startswith("zoo://"):
        from detectron2.data import DatasetCatalog

        rec = DatasetCatalog.get("shapes_ow_val_open")[0]
        image = hyp2former.build_mapper(cfg, False)(rec)
    tc, th = [], []
    with torch.no_grad():
        for i in range(reps + 2):
            for hook, store in ((closed, tc), (hier, th)):
                model.inference_hook = hook
                t0 = time.perf_counter()
                model([image])
                if i >= 2:
                    store.append(time.perf_counter() - t0)
    mc, mh = statistics.median(tc), statistics.median(th)
    return {"name": f"e2e_{name}", "closed_s": round(mc, 4), "hierarchy_s": round(mh, 4), "ratio": round(mh / mc, 4)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=50)
    ap.add_argument("--e2e-reps", type=int, default=7)
    ap.add_argument("--e2e", default=",".join(E2E))
    ap.add_argument("--json", default="")
    args = ap.parse_args()
    hook = bench_hook(args.reps)
    rows = [bench_e2e(n, args.e2e_reps) for n in args.e2e.split(",") if n]
    print(f"threads: {torch.get_num_threads()}, torch {torch.__version__}")
    print(f"mining hook (Q=100, D=256, {hook['proxies']} COCO H4 proxies): {hook['median_ms']:.3f} ms / image")
    print(f"{'case':<22} {'closed s':>10} {'hierarchy s':>12} {'ratio':>7}")
    for r in rows:
        print(f"{r['name']:<22} {r['closed_s']:>10.4f} {r['hierarchy_s']:>12.4f} {r['ratio']:>7.3f}")
    write_json(args.json, {"hook": hook, "cases": rows})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
