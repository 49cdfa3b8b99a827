#!/usr/bin/env python
"""``MODEL.PRECISION bfloat16`` against float32: accuracy on the zoo's splits (paired intervals)
and the mining's selections, and the network's time per image in each precision.

    python benchmarks/bench_precision.py [--models shapes_ow/hyp2former_mnv2 ...]
        [--splits val_closed val_open] [--first32] [--json PATH]

For each model, each split with its shipped settings (``val_closed`` in closed mode, ``val_open``
with the model's mining), one pass in float32 and one in bfloat16 (the network under
``torch.autocast``; everything after it float32): PQ / PQ_known / PQ_unk of both, the paired 95 %
bootstrap interval of each difference (bfloat16 − float32, 1,000 resamples over the images), and
on ``val_open`` the share of float32's unknown segments that bfloat16 predicts too (the same
pixels at IoU > 0.5) and of bfloat16's that float32 predicts. ``--first32``: the registered
32-image subsets (``shapes_ow_first32_*``) instead of the whole splits. Seconds per image are
whole passes (network and post-processing), as the evaluator times them.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(REPO)]

from benchmarks_common import help_first


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", nargs="+", default=["shapes_ow/hyp2former_mnv2", "shapes_ow/mask2former_mnv2"])
    ap.add_argument("--splits", nargs="+", default=["val_closed", "val_open"], choices=["val_closed", "val_open"])
    ap.add_argument("--first32", action="store_true")
    ap.add_argument("--json", default="")
    return ap


help_first(parser)  # --help answers here, before the heavy imports below

from hyp2former_eval.command import thread_policy

thread_policy()

import numpy as np
import torch

from benchmarks_common import write_json
from hyp2former.experiments import protocol as owp
from hyp2former_eval.bootstrap import Bootstrap
from hyp2former_eval.files import read_id_png

KEYS = ("PQ_known", "PQ_unk", "PQ_all")


def unknown_agreement(a_dir: Path, b_dir: Path, unknown: int) -> tuple[float, float, int, int]:
    """Share of ``a``'s unknown segments that ``b`` predicts too (IoU > 0.5) and the reverse,
    with the counts, from two prediction folders of the same images."""
    import json

    a = {x["image_id"]: x for x in json.loads((a_dir / "predictions.json").read_text())["annotations"]}
    b = {x["image_id"]: x for x in json.loads((b_dir / "predictions.json").read_text())["annotations"]}
    hits = [0, 0]
    totals = [0, 0]
    for img, pa in a.items():
        pb = b[img]
        ma, mb = read_id_png(a_dir / "panoptic" / pa["file_name"]), read_id_png(b_dir / "panoptic" / pb["file_name"])
        ua = [s["id"] for s in pa["segments_info"] if s["category_id"] == unknown]
        ub = [s["id"] for s in pb["segments_info"] if s["category_id"] == unknown]
        for k, (mine, theirs, m1, m2) in enumerate(((ua, ub, ma, mb), (ub, ua, mb, ma))):
            for s in mine:
                totals[k] += 1
                x = m1 == s
                if any(np.logical_and(x, m2 == t).sum() / np.logical_or(x, m2 == t).sum() > 0.5 for t in theirs):
                    hits[k] += 1
    return (hits[0] / max(1, totals[0]), hits[1] / max(1, totals[1]), totals[0], totals[1])


def main() -> int:
    args = parser().parse_args()
    from detectron2.data import MetadataCatalog

    work = Path(tempfile.mkdtemp(prefix="bench_precision_"))
    boot = Bootstrap(1000, 0, 0.95)
    out: dict = {}
    for name in args.models:
        mining = str(owp.model_config(name).MODEL.HYP2FORMER.MINING.MODE)
        for split in args.splits:
            dataset = f"shapes_ow{'_first32' if args.first32 else ''}_{split}"
            mode = "closed" if split == "val_closed" else mining
            runs = {}
            for precision in ("float32", "bfloat16"):
                print(f"[bench] {name} {dataset} {mode} {precision} ...", flush=True)
                runs[precision] = owp.evaluate(name, mode, dataset, precision=precision, loader_workers=0,
                                               predictions_dir=work / name.replace("/", "_") / precision)
            a, b = runs["float32"], runs["bfloat16"]
            paired = boot.paired(b["per_image"], a["per_image"], split=int(split == "val_open"),
                                 names=("bfloat16", "float32"))["percent"]
            row = {"mode": mode, "images": a["images"],
                   "s_per_image": {p: r["s_per_image"] for p, r in runs.items()},
                   "float32": {k: a["metrics"].get(m) for k, m in (("PQ_known", "PQ"), ("PQ_unk", "PQ_unk"),
                                                                    ("PQ_all", "PQ_all"))},
                   "bfloat16": {k: b["metrics"].get(m) for k, m in (("PQ_known", "PQ"), ("PQ_unk", "PQ_unk"),
                                                                     ("PQ_all", "PQ_all"))},
                   "paired": {k: paired[k] for k in KEYS if k in paired}}
            if split == "val_open" and mode != "closed":
                unk = MetadataCatalog.get(dataset).unknown_dataset_id
                base = work / name.replace("/", "_")
                row["unknowns_kept"] = unknown_agreement(base / "float32" / dataset, base / "bfloat16" / dataset, unk)
            out[f"{name} {dataset}"] = row
    print(f"\nbfloat16 - float32 (paired 95 % interval over images, 1,000 resamples); torch {torch.__version__}, "
          f"{torch.get_num_threads()} threads")
    print(f"{'model, split':52s} {'key':9s} {'float32':>8s} {'bfloat16':>8s} {'difference':>26s}")
    for label, r in out.items():
        for k in KEYS:
            if k not in r["paired"] or r["float32"][k] is None or (k == "PQ_unk" and r["mode"] == "closed"):
                continue  # closed mode on val_closed: no unknown, predicted or in the GT
            p = r["paired"][k]
            print(f"{label:52s} {k:9s} {r['float32'][k]:8.2f} {r['bfloat16'][k]:8.2f} "
                  f"{p['difference']:+8.2f} [{p['low']:+6.2f}, {p['high']:+6.2f}]")
        print(f"{'':52s} s / image: float32 {r['s_per_image']['float32']:.3f}, bfloat16 "
              f"{r['s_per_image']['bfloat16']:.3f}")
        if "unknowns_kept" in r:
            fa, fb, na, nb = r["unknowns_kept"]
            print(f"{'':52s} unknown segments: {100 * fa:.1f} % of float32's {na} also bfloat16's, "
                  f"{100 * fb:.1f} % of bfloat16's {nb} also float32's")
    write_json(args.json, {"rows": out})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
