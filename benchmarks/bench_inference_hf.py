#!/usr/bin/env python
"""Inference time of our Mask2Former against Hugging Face ``transformers``' Mask2Former.

    python benchmarks/bench_inference_hf.py [--reps 7] [--warmup 2] [--height 512 --width 1024]
        [--threads 2] [--profile] [--json output/bench/inference_hf.json]

Same architecture on both sides: ResNet-50, 100 queries, 6 deformable encoder layers, 9
masked-attention decoder layers, 133 classes, random weights (seeded). One image, side by side
in one process, ABBA order; the table gives medians, the ratio of the medians and ``paired``
(the median of the per-pair ratios ours / HF).

* **ours**: ``configs/coco/mask2former_R50_ow.yaml`` (hyperbolic parts off, closed-world
  panoptic), ``model([{"image", "height", "width"}])`` in ``torch.inference_mode``, i.e. the
  forward *with* the panoptic post-processing at full resolution; random weights keep no query
  at the default object threshold (0.8), so **ours, all kept** also runs it at threshold 0,
  where every query's mask is upsampled and competes (the costliest case).
* **hf**: ``Mask2FormerForUniversalSegmentation`` forward plus the upsampling of its mask logits
  to the image size (what a panoptic result needs at least; HF's own panoptic post-processing
  on top is timed as ``hf+panoptic``).

``--profile`` adds the split of our time into backbone, pixel decoder, transformer decoder
and post-processing (``torch.profiler`` record functions would perturb the timings; this
times the stages directly, median over the reps).

Needs ``transformers`` (setup.py's ``bench`` extra; ``make bench`` installs it).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

from benchmarks_common import help_first


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=7)
    ap.add_argument("--warmup", type=int, default=2)
    ap.add_argument("--height", type=int, default=512)
    ap.add_argument("--width", type=int, default=1024)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--profile", action="store_true")
    ap.add_argument("--json", default="")
    return ap


help_first(parser)  # --help answers here, before the heavy imports below

import torch
import torch.nn.functional as F

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "benchmarks"))

from benchmarks_common import register_coco133, write_json


def build_ours(extra: list[str] | None = None):
    from detectron2.modeling import build_model

    import hyp2former

    cfg = hyp2former.load_config(str(REPO / "configs/coco/mask2former_R50_ow.yaml"), [
        "MODEL.SEM_SEG_HEAD.NUM_CLASSES", "133", "MODEL.WEIGHTS", "", "MODEL.DEVICE", "cpu",
        "MODEL.HYP2FORMER.MINING.MODE", "closed", "DATASETS.TRAIN", f"('{register_coco133()}',)",
        "DATASETS.TEST", "()", *(extra or [])])
    torch.manual_seed(0)
    return build_model(cfg).eval()


def build_hf():
    from transformers import Mask2FormerConfig, Mask2FormerForUniversalSegmentation, ResNetConfig

    backbone = ResNetConfig(depths=[3, 4, 6, 3], hidden_sizes=[256, 512, 1024, 2048], layer_type="bottleneck",
                            out_features=["stage1", "stage2", "stage3", "stage4"])
    cfg = Mask2FormerConfig(backbone_config=backbone, num_labels=133, num_queries=100, encoder_layers=6,
                            decoder_layers=10, hidden_dim=256, feature_size=256, mask_feature_size=256)
    torch.manual_seed(0)
    return Mask2FormerForUniversalSegmentation(cfg).eval()


def n_params(model: torch.nn.Module) -> float:
    return sum(p.numel() for p in model.parameters()) / 1e6


class Runner:
    """The timed calls of one image (``[3, H, W]`` uint8) on both sides."""

    def __init__(self, h: int, w: int) -> None:
        self.ours, self.hf = build_ours(), build_hf()
        # Random weights keep no query at the default threshold (0.8), so the default run does no
        # mask upsampling; with threshold 0 every query competes: the costliest post-processing.
        self.ours_all = build_ours(["MODEL.MASK_FORMER.TEST.OBJECT_MASK_THRESHOLD", "0.0"])
        self.ours_all.load_state_dict(self.ours.state_dict())
        g = torch.Generator().manual_seed(0)
        self.image = torch.randint(0, 256, (3, h, w), dtype=torch.uint8, generator=g)
        # HF gets the input our model normalises itself to (its config's PIXEL_MEAN / PIXEL_STD).
        self.pixel_values = ((self.image.float() - self.ours.pixel_mean) / self.ours.pixel_std)[None]
        self.h, self.w = h, w
        from transformers import Mask2FormerImageProcessor

        self.processor = Mask2FormerImageProcessor()

    def run_ours(self, all_queries: bool = False) -> float:
        model = self.ours_all if all_queries else self.ours
        t0 = time.perf_counter()
        with torch.inference_mode():
            out = model([{"image": self.image, "height": self.h, "width": self.w}])
        assert out[0]["panoptic_seg"][0].shape == (self.h, self.w)
        return time.perf_counter() - t0

    def run_hf(self, panoptic: bool = False) -> float:
        t0 = time.perf_counter()
        with torch.inference_mode():
            out = self.hf(pixel_values=self.pixel_values)
            if panoptic:
                res = self.processor.post_process_panoptic_segmentation(out, target_sizes=[(self.h, self.w)],
                                                                   label_ids_to_fuse=set())
                assert res[0]["segmentation"].shape == (self.h, self.w)
            else:
                masks = F.interpolate(out.masks_queries_logits, size=(self.h, self.w), mode="bilinear",
                                      align_corners=False)
                assert masks.shape[-2:] == (self.h, self.w)
        return time.perf_counter() - t0

    def profile_ours(self) -> dict[str, float]:
        """Seconds per stage of our forward (backbone, pixel decoder, decoder, post-processing)."""
        m = self.ours
        times = {}
        with torch.inference_mode():
            t0 = time.perf_counter()
            images = m.preprocess([{"image": self.image, "height": self.h, "width": self.w}])
            feats = m.backbone(images.tensor)
            t1 = time.perf_counter()
            head = m.sem_seg_head
            mask_features, _, multi_scale = head.pixel_decoder.forward_features(feats)
            t2 = time.perf_counter()
            outputs = head.predictor(multi_scale, mask_features)
            t3 = time.perf_counter()
            m.inference([{"image": self.image, "height": self.h, "width": self.w}], images, outputs)
            t4 = time.perf_counter()
        times.update(backbone=t1 - t0, pixel_decoder=t2 - t1, transformer_decoder=t3 - t2, postprocess=t4 - t3)
        return times


def main() -> int:
    args = parser().parse_args()
    torch.set_num_threads(args.threads)
    r = Runner(args.height, args.width)
    ours, ours_all, hf, hfp, prof = [], [], [], [], []
    for i in range(args.warmup + args.reps):
        if i % 2 == 0:  # ABBA
            a, b = r.run_ours(), r.run_hf()
            c, d = r.run_hf(panoptic=True), r.run_ours(all_queries=True)
        else:
            d, c = r.run_ours(all_queries=True), r.run_hf(panoptic=True)
            b, a = r.run_hf(), r.run_ours()
        p = r.profile_ours() if args.profile else None
        if i >= args.warmup:
            ours.append(a), hf.append(b), hfp.append(c), ours_all.append(d)
            if p:
                prof.append(p)
    med = statistics.median
    row = {"image": [args.height, args.width], "reps": args.reps,
           "params_m": {"ours": round(n_params(r.ours), 2), "hf": round(n_params(r.hf), 2)},
           "ours_s": round(med(ours), 4), "hf_s": round(med(hf), 4), "hf_panoptic_s": round(med(hfp), 4),
           "ratio": round(med(ours) / med(hf), 4), "ratio_paired": round(med(a / b for a, b in zip(ours, hf)), 4),
           "ratio_vs_hf_panoptic": round(med(ours) / med(hfp), 4),
           "ours_all_queries_s": round(med(ours_all), 4),
           "ratio_all_queries": round(med(ours_all) / med(hf), 4),
           "ratio_all_queries_paired": round(med(a / b for a, b in zip(ours_all, hf)), 4),
           "ours_reps_s": [round(x, 4) for x in ours], "hf_reps_s": [round(x, 4) for x in hf]}
    if prof:
        row["ours_stages_s"] = {k: round(med(p[k] for p in prof), 4) for k in prof[0]}
    print(f"threads {torch.get_num_threads()}, torch {torch.__version__}, image {args.height}x{args.width}, "
          f"params ours {row['params_m']['ours']} M / hf {row['params_m']['hf']} M")
    print(f"{'variant':<34} {'s':>7} {'/ hf':>7} {'paired':>7}")
    print(f"{'hf: forward + mask upsampling':<34} {row['hf_s']:>7.3f} {1:>7.3f} {1:>7.3f}")
    print(f"{'hf: forward + panoptic post-proc.':<34} {row['hf_panoptic_s']:>7.3f} "
          f"{row['hf_panoptic_s'] / row['hf_s']:>7.3f} {'':>7}")
    print(f"{'ours: forward + panoptic':<34} {row['ours_s']:>7.3f} {row['ratio']:>7.3f} {row['ratio_paired']:>7.3f}")
    print(f"{'ours: forward + panoptic, all kept':<34} {row['ours_all_queries_s']:>7.3f} "
          f"{row['ratio_all_queries']:>7.3f} {row['ratio_all_queries_paired']:>7.3f}")
    if prof:
        print("ours by stage (s): " + ", ".join(f"{k} {v:.3f}" for k, v in row["ours_stages_s"].items()))
    write_json(args.json, row)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
