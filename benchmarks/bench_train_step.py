#!/usr/bin/env python
"""Training-iteration time of Hyp2Former vs the same model with the hyperbolic parts off.

    python benchmarks/bench_train_step.py [--reps 7] [--cases shapes,r50_coco133_512] [--json PATH]

Both models are built in this process and stepped alternately in ABBA order on the same
synthetic batch, so drift of the machine affects both alike; the table gives medians, the
ratio of the medians and ``paired``, the median of the per-pair ratios Hyp2Former / baseline.
One iteration = forward, losses, backward and the optimizer step (the real optimizer builder,
with its parameter groups and clipping). The extra time of Hyp2Former is also split (paired
medians of forward with losses, backward, optimizer) and the hyperbolic branch's forward and
``L_hyp``'s forward are timed on their own.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

from benchmarks_common import help_first

CASES = {
    # name: (config, overrides, batch size, image side)
    "shapes": ("configs/shapes_ow/hyp2former_mnv2.yaml", ["MODEL.MOBILENET_V2.PRETRAINED", ""], 8, 128),
    "r50_coco133_512": (
        "configs/coco/hyp2former_R50_ow.yaml",
        ["MODEL.SEM_SEG_HEAD.NUM_CLASSES", "133", "MODEL.HYP2FORMER.HIERARCHY", "coco_panoptic_h4.yaml",
         "MODEL.WEIGHTS", "", "SOLVER.AMP.ENABLED", "False"],
        1, 512,
    ),
}


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=7)
    ap.add_argument("--warmup", type=int, default=2)
    ap.add_argument("--cases", default=",".join(CASES))
    ap.add_argument("--json", default="")
    return ap


help_first(parser)  # --help answers here, before the heavy imports below

import torch
from detectron2.data import MetadataCatalog
from detectron2.modeling import build_model
from detectron2.structures import BitMasks, Instances

import hyp2former
from benchmarks_common import register_coco133, write_json

REPO = Path(__file__).resolve().parent.parent


def batch(n: int, side: int, num_classes: int, thing_ids: list[int], seed: int = 0) -> list[dict]:
    """Synthetic images with 6 rectangles each (things and stuff), masks disjoint by painting order."""
    g = torch.Generator().manual_seed(seed)
    out = []
    for _ in range(n):
        ids = torch.zeros(side, side, dtype=torch.long)
        classes = []
        for k in range(1, 7):
            y0, x0 = torch.randint(0, side // 2, (2,), generator=g).tolist()
            h, w = torch.randint(side // 8, side // 2, (2,), generator=g).tolist()
            ids[y0:y0 + h, x0:x0 + w] = k
            classes.append(int(torch.randint(0, num_classes, (1,), generator=g)))
        masks = torch.stack([ids == k for k in range(1, 7)])
        keep = masks.flatten(1).any(1)
        inst = Instances((side, side))
        inst.gt_classes = torch.tensor(classes)[keep]
        inst.gt_masks = BitMasks(masks[keep])
        out.append({"image": torch.randint(0, 255, (3, side, side), dtype=torch.uint8), "instances": inst})
    return out


def build(cfg_file: str, opts: list[str], hyperbolic: bool, train_name: str | None):
    extra = ["MODEL.DEVICE", "cpu", "MODEL.HYP2FORMER.HYPERBOLIC_ON", str(hyperbolic),
             "MODEL.HYP2FORMER.MINING.MODE", "closed"]  # training does not mine
    if train_name:
        extra += ["DATASETS.TRAIN", f"('{train_name}',)"]
    cfg = hyp2former.load_config(str(REPO / cfg_file), opts + extra)
    torch.manual_seed(0)
    model = build_model(cfg).train()
    return cfg, model, hyp2former.build_optimizer(cfg, model)


PARTS = ("forward", "backward", "optimizer")


def step(model, opt, data, parts: list | None = None) -> float:
    """One iteration's seconds; ``parts`` gets ``(forward with losses, backward, optimizer)``."""
    t0 = time.perf_counter()
    losses = model(data)
    total = sum(losses.values())
    t1 = time.perf_counter()
    opt.zero_grad(set_to_none=True)
    total.backward()
    t2 = time.perf_counter()
    opt.step()
    t3 = time.perf_counter()
    if parts is not None:
        parts.append((t1 - t0, t2 - t1, t3 - t2))
    return t3 - t0


class BranchTimers:
    """Seconds of the hyperbolic branch's forward and of ``L_hyp``'s forward, per call."""

    def __init__(self) -> None:
        from hyp2former.hyperbolic.branch import HyperbolicBranch
        from hyp2former.hyperbolic.loss import HierarchicalProxyAnchorLoss

        self.times: dict[str, list[float]] = {"branch": [], "loss": []}
        self._saved = [(HyperbolicBranch, "forward", "branch"), (HierarchicalProxyAnchorLoss, "stages_forward", "loss")]
        self._orig = [getattr(c, n) for c, n, _ in self._saved]
        for (cls, name, key), fn in zip(self._saved, self._orig):
            setattr(cls, name, self._timed(fn, key))

    def _timed(self, fn, key: str):
        def timed(*a, **k):
            t0 = time.perf_counter()
            out = fn(*a, **k)
            self.times[key].append(time.perf_counter() - t0)
            return out
        return timed

    def close(self) -> None:
        for (cls, name, _), fn in zip(self._saved, self._orig):
            setattr(cls, name, fn)


def run_case(name: str, reps: int, warmup: int) -> dict:
    cfg_file, opts, bs, side = CASES[name]
    train_name = register_coco133() if name.startswith("r50_coco133") else None
    cfg_b, base, opt_b = build(cfg_file, opts, False, train_name)
    _, hyp, opt_h = build(cfg_file, opts, True, train_name)
    meta = MetadataCatalog.get(cfg_b.DATASETS.TRAIN[0])
    data = batch(bs, side, cfg_b.MODEL.SEM_SEG_HEAD.NUM_CLASSES, list(meta.thing_dataset_id_to_contiguous_id.values()))
    tb, th, pb, ph = [], [], [], []
    timers = BranchTimers()
    for i in range(warmup + reps):
        parts_b, parts_h = (pb, ph) if i >= warmup else (None, None)
        if i % 2 == 0:  # ABBA order, so that neither variant always runs second
            b = step(base, opt_b, data, parts_b)
            h = step(hyp, opt_h, data, parts_h)
        else:
            h = step(hyp, opt_h, data, parts_h)
            b = step(base, opt_b, data, parts_b)
        if i >= warmup:
            tb.append(b)
            th.append(h)
    timers.close()
    mb, mh = statistics.median(tb), statistics.median(th)
    paired = statistics.median(x / y for x, y in zip(th, tb))
    return {"name": name, "batch": bs, "image": side, "reps": reps, "baseline_s": round(mb, 4),
            "hyp2former_s": round(mh, 4), "ratio": round(mh / mb, 4), "ratio_paired": round(paired, 4),
            # paired differences Hyp2Former - baseline per part of the iteration, and the branch's own forwards
            "extra_ms": {p: round(1e3 * statistics.median(h[j] - b[j] for h, b in zip(ph, pb)), 2)
                         for j, p in enumerate(PARTS)},
            "branch_forward_ms": round(1e3 * statistics.median(timers.times["branch"][warmup:] or [0.0]), 2),
            "l_hyp_forward_ms": round(1e3 * statistics.median(timers.times["loss"][warmup:] or [0.0]), 2),
            "baseline_all_s": [round(x, 4) for x in tb], "hyp2former_all_s": [round(x, 4) for x in th]}


def main() -> int:
    args = parser().parse_args()
    rows = [run_case(c, args.reps, args.warmup) for c in args.cases.split(",") if c]
    print(f"threads: {torch.get_num_threads()}, torch {torch.__version__}")
    print(f"{'case':<18} {'batch':>5} {'px':>5} {'baseline s/it':>14} {'hyp2former s/it':>16} {'ratio':>7} "
          f"{'paired':>7}")
    for r in rows:
        print(f"{r['name']:<18} {r['batch']:>5} {r['image']:>5} {r['baseline_s']:>14.4f} "
              f"{r['hyp2former_s']:>16.4f} {r['ratio']:>7.3f} {r['ratio_paired']:>7.3f}")
    for r in rows:
        e = r["extra_ms"]
        print(f"{r['name']}: Hyp2Former - baseline, paired medians: forward {e['forward']:.1f} ms, backward "
              f"{e['backward']:.1f} ms, optimizer {e['optimizer']:.1f} ms; the branch's forward "
              f"{r['branch_forward_ms']:.2f} ms, L_hyp's forward (all stages) {r['l_hyp_forward_ms']:.2f} ms")
    write_json(args.json, {"cases": rows})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
