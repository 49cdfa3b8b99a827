#!/usr/bin/env python
"""Unknown-mining cost: the hook alone, and end-to-end inference with and without it.

    python benchmarks/bench_mining.py [--reps 50] [--e2e-reps 7] [--json PATH]

1. ``mining``: distances of Q = 100 query embeddings (D = 256) to the COCO H4 proxies (133
   classes) plus the hierarchy scores and the candidate selection, per image (batch 1); also
   the hook alone on given distances. ``--rounds`` rounds of ``--reps``, interleaved; the
   median over all samples and the spread of the round medians (this machine's speed drifts).
2. ``e2e``: one model (the same weights), inference on the same image with ``closed`` and
   with ``hierarchy`` mining, in back-to-back blocks (10 calls for the small model, 1 for R50;
   a block's time is its median) in ABBA order, ``--e2e-reps`` pairs of blocks; ``ratio`` is
   the ratio of the medians, ``ratio_paired`` the median of the per-pair ratios (robust to the
   slow drifts of this machine's speed).
   The difference includes the mask competition over the extra (unknown) segments. Because
   the whole-model times are noisy here, the same run is also split: the network forward
   (identical in both modes) and, on each forward's outputs, the post-processing (the
   pipeline: selections, hook, cap, merge) of each variant, interleaved 5 times;
   ``ratio_parts = (forward + post_hierarchy) / (forward + post_closed)``, medians, for the
   config's ``MINING.TOP_K_SCOPE`` and K; beside it the other scope at the same K, the
   ``segments`` cap left to the competition on every candidate's full-resolution mask, and the
   competition's other way (whole masks upsampled at once; closed mode and the config's scope):
   the same answers by the stages' other ways, forced (``bench_cost_curves.other_ways``).
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

from benchmarks_common import help_first

E2E = {
    # (config, opts, image side, calls per timed block)
    # The zoo model's trained weights on a real val_open image: closed mode keeps its known
    # segments, hierarchy mode adds the mined ones (random weights would keep nothing in closed
    # mode and make the mask competition look free).
    "shapes_128_zoo": ("zoo://shapes_ow/hyp2former_mnv2", [], 128, 10),
    # The same trained model at the R50 case's output size: 4 x 8 val_open images side by side,
    # 512 x 1024 (trained masks: confident away from their borders).
    "shapes_512x1024_zoo": ("zoo://shapes_ow/hyp2former_mnv2", ["INPUT.MAX_SIZE_TEST", "1024"], 512, 1),
    # No trained R50 exists here: random weights (closed mode then keeps almost no query).
    "r50_coco133_512": ("configs/coco/hyp2former_R50_ow.yaml", ["MODEL.WEIGHTS", ""], 512, 1),
}


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=200)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--e2e-reps", type=int, default=7)
    ap.add_argument("--e2e", default=",".join(E2E))
    ap.add_argument("--json", default="")
    return ap


help_first(parser)  # --help answers here, before the heavy imports below

import torch
from bench_cost_curves import PARTS, other_ways, staged
from detectron2.modeling import build_model

import hyp2former
from benchmarks_common import register_coco133, write_json
from hyp2former.hyperbolic import HierarchicalProxies, load_hierarchy, lorentz
from hyp2former.modeling.postprocess import ClosedWorld, HierarchyMining
from hyp2former_data.coco import coco_categories

REPO = Path(__file__).resolve().parent.parent


def bench_hook(reps: int, rounds: int = 5, q: int = 100, dim: int = 256) -> dict:
    cats = coco_categories()
    h = load_hierarchy("coco_panoptic_h4.yaml", [c["name"] for c in cats], [c["name"] for c in cats if c["isthing"]])
    proxies = HierarchicalProxies(h, dim)(0.1).detach()
    hook = HierarchyMining(h, len(cats) + 1, [2, 4, 2], [2, 3, 3, 0.5], beta=4.0, top_k=10)
    emb = lorentz.exp_map0(torch.randn(1, q, dim) * 0.1, 0.1)
    logits = torch.randn(1, q, len(cats) + 1)
    known = torch.zeros(1, q, dtype=torch.bool)
    d = lorentz.pairwise_dist(emb, proxies, 0.1)
    full, alone, medians = [], [], []
    with torch.no_grad():
        for _ in range(rounds):
            this = []
            for i in range(reps + 5):
                t0 = time.perf_counter()
                hook(logits, known, lorentz.pairwise_dist(emb, proxies, 0.1))
                t1 = time.perf_counter()
                hook(logits, known, d)
                t2 = time.perf_counter()
                if i >= 5:
                    this.append(t1 - t0)
                    alone.append(t2 - t1)
            full += this
            medians.append(statistics.median(this))
    return {"name": "mining_hook_Q100_coco133", "proxies": h.num_nodes,
            "median_ms": round(1e3 * statistics.median(full), 4),
            "round_medians_ms": [round(1e3 * m, 4) for m in medians],
            "hook_only_median_ms": round(1e3 * statistics.median(alone), 4)}


def bench_e2e(name: str, reps: int) -> dict:
    cfg_file, opts, side, block = E2E[name]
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
    pp = model.postprocess
    hier = pp.mining.hook
    closed = ClosedWorld()
    scope = hier.top_k_scope
    other = "queries" if scope == "segments" else "segments"
    image = {"image": torch.randint(0, 255, (3, side, side), dtype=torch.uint8)}
    if cfg_file.startswith("zoo://"):
        from detectron2.data import DatasetCatalog

        recs = DatasetCatalog.get("shapes_ow_val_open")
        image = hyp2former.build_mapper(cfg, False)(recs[0])
        if side > 128:  # a mosaic of val_open images at their own 128 px: side x 2 side
            from detectron2.data.detection_utils import read_image

            tiles = [torch.as_tensor(read_image(r["file_name"], format=cfg.INPUT.FORMAT).copy()).permute(2, 0, 1)
                     for r in recs[: (side // 128) * (2 * side // 128)]]
            rows = [torch.cat(tiles[i:i + 2 * side // 128], 2) for i in range(0, len(tiles), 2 * side // 128)]
            image = {"image": torch.cat(rows, 1)}
    tc, th = [], []
    with torch.no_grad():
        for i in range(reps + 2):
            pair = ((closed, tc), (hier, th)) if i % 2 == 0 else ((hier, th), (closed, tc))  # ABBA
            for hook, store in pair:
                pp.mining.hook = hook
                times = []
                for _ in range(block):
                    t0 = time.perf_counter()
                    model([image])
                    times.append(time.perf_counter() - t0)
                if i >= 2:
                    store.append(statistics.median(times))
        # The same, split: the network forward, then the post-processing of both modes
        # (interleaved, 5 each) on its outputs.
        images = model.preprocess([image])
        fwd = []
        # name -> (hook, K scope, the cap left to the competition, the competition on whole masks)
        variants = {"closed": (closed, scope, False, False), "hierarchy": (hier, scope, False, False),
                    "other_scope": (hier, other, False, False), "full_cap": (hier, "segments", True, False),
                    "closed_whole": (closed, scope, False, True), "hierarchy_whole": (hier, scope, False, True)}
        post: dict[str, list[float]] = {k: [] for k in variants}
        parts_closed: list[dict] = []
        parts_hier: list[dict] = []
        for i in range(reps + 2):
            t0 = time.perf_counter()
            outputs = model.network_outputs(images)
            if i >= 2:
                fwd.append(time.perf_counter() - t0)
            for _ in range(5):
                for variant, (hook, this_scope, by_competition, whole) in variants.items():
                    pp.mining.hook, hier.top_k_scope = hook, this_scope
                    with other_ways(cap_by_competition=by_competition, whole_masks=whole):
                        t0 = time.perf_counter()
                        model.inference([image], images, outputs)
                        if i >= 2:
                            post[variant].append(time.perf_counter() - t0)
                for hook, store in ((closed, parts_closed), (hier, parts_hier)):  # the shipped route by stages
                    pp.mining.hook, hier.top_k_scope = hook, scope
                    t, _ = staged(model, [image], images, outputs)
                    if i >= 2:
                        store.append(t)
        pp.mining.hook, hier.top_k_scope = hier, scope
    mc, mh = statistics.median(tc), statistics.median(th)
    f = statistics.median(fwd)
    ms = {k: statistics.median(v) for k, v in post.items()}
    c = ms["closed"]
    paired = statistics.median(h / c for h, c in zip(th, tc))  # each pair ran back to back
    return {"name": f"e2e_{name}", "scope": scope, "top_k": hier.top_k, "closed_s": round(mc, 4),
            "hierarchy_s": round(mh, 4), "ratio": round(mh / mc, 4), "ratio_paired": round(paired, 4),
            "forward_s": round(f, 4), **{f"post_{k}_ms": round(1e3 * v, 3) for k, v in ms.items()},
            **{f"ratio_parts{'' if k == 'hierarchy' else '_' + k}": round((f + v) / (f + c), 4)
               for k, v in ms.items() if k in ("hierarchy", "other_scope", "full_cap")},
            # the shipped route's stages (ms): closed mode and hierarchy mining
            "parts_closed_ms": {k: round(1e3 * statistics.median(t[k] for t in parts_closed), 3) for k in PARTS},
            "parts_hierarchy_ms": {k: round(1e3 * statistics.median(t[k] for t in parts_hier), 3) for k in PARTS}}


def main() -> int:
    args = parser().parse_args()
    hook = bench_hook(args.reps, args.rounds)
    rows = [bench_e2e(n, args.e2e_reps) for n in args.e2e.split(",") if n]
    print(f"threads: {torch.get_num_threads()}, torch {torch.__version__}")
    print(f"mining (Q=100, D=256, {hook['proxies']} COCO H4 proxies): distances + hook "
          f"{hook['median_ms']:.3f} ms / image (round medians {min(hook['round_medians_ms']):.3f} .. "
          f"{max(hook['round_medians_ms']):.3f}); "
          f"hook alone {hook['hook_only_median_ms']:.3f} ms")
    print("post-processing ms: closed; hierarchy (the config's scope and K); the other scope; the segments cap on "
          "full-resolution masks; closed and hierarchy with the competition on whole masks")
    print(f"{'case':<22} {'scope':>8} {'K':>3} {'closed s':>9} {'hier s':>8} {'ratio':>6} {'paired':>6} | "
          f"{'forward s':>9} {'closed':>7} {'hier':>7} {'ratio_parts':>11} | {'other':>7} {'ratio':>6} | "
          f"{'full cap':>8} {'ratio':>6} | {'closed whole':>12} {'hier whole':>10}")
    for r in rows:
        print(f"{r['name']:<22} {r['scope']:>8} {r['top_k']:>3} {r['closed_s']:>9.4f} {r['hierarchy_s']:>8.4f} "
              f"{r['ratio']:>6.3f} {r['ratio_paired']:>6.3f} | {r['forward_s']:>9.4f} {r['post_closed_ms']:>7.2f} "
              f"{r['post_hierarchy_ms']:>7.2f} {r['ratio_parts']:>11.3f} | {r['post_other_scope_ms']:>7.2f} "
              f"{r['ratio_parts_other_scope']:>6.3f} | {r['post_full_cap_ms']:>8.2f} "
              f"{r['ratio_parts_full_cap']:>6.3f} | "
              f"{r['post_closed_whole_ms']:>12.2f} {r['post_hierarchy_whole_ms']:>10.2f}")
    print("the shipped route by stages, ms (closed -> hierarchy): " + "; ".join(
        f"{r['name']}: " + ", ".join(f"{p} {r['parts_closed_ms'][p]:.2f} -> {r['parts_hierarchy_ms'][p]:.2f}"
                                     for p in PARTS) for r in rows))
    write_json(args.json, {"hook": hook, "cases": rows})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
