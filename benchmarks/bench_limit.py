#!/usr/bin/env python
"""The network forward against this machine's limit: its matrix-product rate, the forward's
multiply-adds per stage, each stage's time and efficiency, and the forward's time ÷ its floor.

    python benchmarks/bench_limit.py [--reps 3] [--matmul 4096] [--precision float32 bfloat16]
        [--models r50_512x1024 r50_1024x2048 zoo_128] [--compile] [--rewrites fold channels_last ...]
        [--profile] [--slow-bfloat16] [--json PATH]

* **Machine**: the median rate of an ``N × N`` matrix product (``--matmul``, 4096) with torch's
  default kernels and threads, in multiply-adds per second, for each ``--precision`` (a precision
  without matrix units here, where one such product would take over 10 s, at a smaller power of
  two, printed).
* **Work**: fvcore's ``FlopCountAnalysis`` of each stage (it counts one multiply-add as one
  "flop": convolutions, linear layers, matrix products, einsums; the deformable attention's
  ``grid_sample`` and the elementwise ops are not counted, as in the figures this is compared
  with) of the R50 recipe (``configs/coco/hyp2former_R50_ow.yaml`` with all 133 COCO classes
  and their H4 hierarchy, 100 queries, random weights) at 512×1024 and 1024×2048, and of the zoo
  model ``shapes_ow/hyp2former_mnv2`` at its 128 px.
* **Time**: each stage run alone on the previous stage's outputs, under
  ``torch.inference_mode``, best of ``--reps`` (after one warm-up); with ``bfloat16``, the same
  stages under ``torch.autocast("cpu", torch.bfloat16)`` (``MODEL.PRECISION bfloat16``'s route).
* **Efficiency** of a stage: its multiply-adds ÷ its time ÷ the machine's rate in that
  precision; **floor**: the forward's multiply-adds ÷ the rate; **× floor**: its time ÷ floor.
* ``--compile``: float32 again with each stage through ``torch.compile`` (``MODEL.COMPILE``'s
  route; the first call's time, a cold compile into an empty inductor cache unless
  ``TORCHINDUCTOR_CACHE_DIR`` is set, printed apart); ``--profile``: each float32
  stage's operators by their own CPU time, where the gap to the floor goes.
* ``--rewrites``: float32 again with each inference rewrite of the eager model, alone and
  combined with ``+``, in the same process: ``fold`` (``MODEL.FOLD_NORMS``: the backbone's batch
  norms folded into its convolutions, :mod:`hyp2former.modeling.inference_copy`) and
  ``channels_last`` (the backbone's weights and input in channels-last memory format, which
  oneDNN's convolutions may prefer); float32 and the rewrites take turns within every repetition
  (a drift of the machine's speed reaches them alike), and each variant's largest difference of
  the backbone's outputs from float32's is printed beside its times.

A bfloat16 matrix product far slower than float32's (a CPU without bfloat16 units, AVX2 only)
skips the R50 models' bfloat16 timing and says so; ``--slow-bfloat16`` times them anyway, one
call of each stage and no warm-up (a slow path compiles nothing: its first call is its speed).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

if "--compile" in sys.argv and "TORCHINDUCTOR_CACHE_DIR" not in os.environ:
    # an empty cache (set before torch loads, which reads it then): the first call's time is a
    # cold compile, as a user's first run sees it
    os.environ["TORCHINDUCTOR_CACHE_DIR"] = tempfile.mkdtemp(prefix="bench_limit_inductor_")

from benchmarks_common import help_first

MODELS = {"r50_512x1024": (512, 1024), "r50_1024x2048": (1024, 2048), "zoo_128": (128, 128)}
REWRITES = ("fold", "channels_last", "fold+channels_last")


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--matmul", type=int, default=4096)
    ap.add_argument("--precision", nargs="+", default=["float32", "bfloat16"],
                    choices=("bfloat16", "float32"))  # MODEL.PRECISION's values (DTYPES)
    ap.add_argument("--models", nargs="+", default=list(MODELS), choices=list(MODELS))
    ap.add_argument("--compile", action="store_true",
                    help="also float32 with each stage through torch.compile (MODEL.COMPILE's route), compile time")
    ap.add_argument("--rewrites", nargs="+", default=[], choices=REWRITES,
                    help="also float32 with each inference rewrite (module docstring), e.g. fold channels_last "
                         "fold+channels_last")
    ap.add_argument("--profile", action="store_true", help="also each float32 stage's top operators by CPU time")
    ap.add_argument("--slow-bfloat16", action="store_true",
                    help="time the R50 stages in bfloat16 even where its products take a slow path (one call "
                         "each, no warm-up: minutes per forward on a CPU without bfloat16 units)")
    ap.add_argument("--json", default="")
    return ap


help_first(parser)  # --help answers here, before the heavy imports below

import torch
from torch import nn

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "benchmarks"))

from benchmarks_common import register_coco133, write_json
from hyp2former.modeling.meta_arch import PRECISIONS as DTYPES  # (MODEL.PRECISION's dtypes)

STAGES = ("backbone", "pixel_decoder", "transformer_decoder", "hyperbolic")


def cpu_line() -> str:
    """The CPU's model name and its vector / matrix extensions that torch's kernels use."""
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return "CPU: unknown"
    model = next((ln.split(":", 1)[1].strip() for ln in text.splitlines() if ln.startswith("model name")), "?")
    flags = set(next((ln.split(":", 1)[1].split() for ln in text.splitlines() if ln.startswith("flags")), []))
    have = [f for f in ("avx2", "avx512f", "avx512_bf16", "amx_bf16", "amx_tile") if f in flags]
    return f"CPU: {model}; {', '.join(have) or 'none of avx2 / avx512 / amx'}; torch capability " \
           f"{torch.backends.cpu.get_cpu_capability()}"


def matmul_rate(n: int, dtype: torch.dtype, reps: int) -> tuple[float, int]:
    """Multiply-adds per second of an ``n × n`` product (median of ``reps``) and the ``n`` used: a
    precision whose 512² probe says that ``n`` would take over 10 s a product (no matrix unit
    for it: a scalar path) is measured at the largest power of two that takes about 2 s."""
    probe = torch.randn(512, 512).to(dtype)
    t0 = time.perf_counter()
    probe @ probe
    rate = 512 ** 3 / max(time.perf_counter() - t0, 1e-9)
    while n > 512 and n ** 3 / rate > 10.0:
        n //= 2
    a, b = torch.randn(n, n).to(dtype), torch.randn(n, n).to(dtype)
    a @ b  # warm-up
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        a @ b
        times.append(time.perf_counter() - t0)
    return n ** 3 / statistics.median(times), n


def build(name: str):
    from detectron2.modeling import build_model

    import hyp2former
    from hyp2former import model_zoo

    if name.startswith("r50"):
        cfg = hyp2former.load_config(str(REPO / "configs/coco/hyp2former_R50_ow.yaml"), [
            "MODEL.SEM_SEG_HEAD.NUM_CLASSES", "133", "MODEL.WEIGHTS", "", "MODEL.DEVICE", "cpu",
            "MODEL.HYP2FORMER.MINING.MODE", "closed", "DATASETS.TRAIN", f"('{register_coco133()}',)",
            "MODEL.HYP2FORMER.HIERARCHY", "coco_panoptic_h4.yaml", "DATASETS.TEST", "()"])
        torch.manual_seed(0)
        return build_model(cfg).eval(), cfg
    cfg = hyp2former.load_config(model_zoo.get_config_file("shapes_ow/hyp2former_mnv2"), ["MODEL.DEVICE", "cpu"])
    model = build_model(cfg).eval()
    model_zoo.load_checkpoint(model, cfg.MODEL.WEIGHTS)
    return model, cfg


class _Stage(nn.Module):
    """One stage as a module of tensors (what fvcore traces)."""

    def __init__(self, model: nn.Module, stage: str) -> None:
        super().__init__()
        self.model, self.stage = model, stage

    def forward(self, *args):
        m = self.model
        if self.stage == "backbone":
            return tuple(m.backbone(args[0]).values())
        if self.stage == "pixel_decoder":
            names = list(m.backbone.output_shape())
            mask_features, _, scales = m.sem_seg_head.pixel_decoder.forward_features(dict(zip(names, args)))
            return (mask_features, *scales)
        if self.stage == "transformer_decoder":
            out = m.sem_seg_head.predictor(list(args[1:]), args[0])
            return out["pred_logits"], out["pred_masks"]
        raise ValueError(self.stage)


def stage_inputs(model: nn.Module, image: torch.Tensor) -> dict[str, tuple]:
    """Each stage's inputs, from one float32 forward (``no_grad``: fvcore traces them later)."""
    with torch.no_grad():
        x = model.preprocess([{"image": image}]).tensor
        feats = model.backbone(x)
        mask_features, _, scales = model.sem_seg_head.pixel_decoder.forward_features(feats)
        outputs = model.sem_seg_head.predictor(scales, mask_features)
    return {"backbone": (x,), "pixel_decoder": tuple(feats.values()),
            "transformer_decoder": (mask_features, *scales), "hyperbolic": outputs}


def count(model: nn.Module, inputs: dict[str, tuple]) -> dict[str, float]:
    """Multiply-adds (G) per stage (fvcore)."""
    from fvcore.nn import FlopCountAnalysis

    out = {}
    for stage in STAGES[:3]:
        fca = FlopCountAnalysis(_Stage(model, stage), inputs[stage])
        fca.unsupported_ops_warnings(False).uncalled_modules_warnings(False)
        with torch.no_grad():
            out[stage] = fca.total() / 1e9
    if model.hyperbolic is not None:
        # the embedding head's linear maps of the decoder's query features (fvcore cannot trace the
        # branch's dict of stages)
        out["hyperbolic"] = _hyperbolic_macs(model.hyperbolic, inputs["hyperbolic"]) / 1e9
    else:
        out["hyperbolic"] = 0.0
    return out


def _hyperbolic_macs(branch: nn.Module, outputs: dict) -> float:
    macs = 0.0
    stages = 1 + len(outputs.get("aux_outputs", []))  # the head embeds every decoder stage's queries
    q = stages * outputs["pred_logits"].shape[0] * outputs["pred_logits"].shape[1]
    for mod in branch.modules():
        if isinstance(mod, nn.Linear):
            macs += q * mod.in_features * mod.out_features
    return macs


def time_stages(model: nn.Module, inputs: dict[str, tuple], reps: int, dtype: torch.dtype,
                compiled: bool = False, compile_s: dict | None = None, warmup: bool = True) -> dict[str, float]:
    """Best-of-``reps`` seconds of each stage alone after one warm-up call (autocast to ``dtype``
    unless float32; ``compiled``: each stage through ``torch.compile``, its compile time into
    ``compile_s``; ``warmup=False``: no warm-up call)."""
    ctx = (contextlib.nullcontext() if dtype == torch.float32
           else torch.autocast("cpu", dtype=dtype))
    out = {}
    for stage in STAGES:
        if stage == "hyperbolic":
            if model.hyperbolic is None:
                out[stage] = 0.0
                continue

            def fn():
                return model.hyperbolic(dict(inputs["hyperbolic"]))
        else:
            mod = _Stage(model, stage)
            if compiled:
                mod = torch.compile(mod, dynamic=False)

            def fn(mod=mod, args=inputs[stage]):
                return mod(*args)
        times = []
        with torch.inference_mode(), ctx:
            if warmup:
                t0 = time.perf_counter()
                fn()
                if compile_s is not None:
                    compile_s[stage] = time.perf_counter() - t0
            for _ in range(reps):
                t0 = time.perf_counter()
                fn()
                times.append(time.perf_counter() - t0)
        out[stage] = min(times)
    return out


def time_interleaved(variants: dict[str, tuple[nn.Module, dict[str, tuple]]], reps: int) -> dict[str, dict]:
    """Best-of-``reps`` float32 seconds of each stage of each variant (``name -> (model, stage
    inputs)``), the variants taking turns within every repetition after one warm-up call each, so
    that a drift of the machine's speed reaches them all alike."""
    calls = {}
    for name, (model, inputs) in variants.items():
        for stage in STAGES:
            if stage == "hyperbolic":
                if model.hyperbolic is not None:
                    calls[name, stage] = lambda m=model, i=inputs: m.hyperbolic(dict(i["hyperbolic"]))
            else:
                calls[name, stage] = lambda mod=_Stage(model, stage), a=inputs[stage]: mod(*a)
    best: dict[tuple[str, str], float] = {}
    with torch.inference_mode():
        for stage in STAGES:
            for rep in range(reps + 1):  # repetition 0: the warm-up
                for name in variants:
                    fn = calls.get((name, stage))
                    if fn is None:
                        best[name, stage] = 0.0
                        continue
                    t0 = time.perf_counter()
                    fn()
                    if rep:
                        best[name, stage] = min(best.get((name, stage), float("inf")), time.perf_counter() - t0)
    return {name: {stage: best[name, stage] for stage in STAGES} for name in variants}


def profile_stages(model: nn.Module, inputs: dict[str, tuple], top: int = 6) -> dict[str, list]:
    """Each float32 stage's ``top`` operators by their own CPU time (torch.profiler, one call after
    a warm-up): ``{stage: [[op, seconds, share of the stage], ...]}``."""
    from torch.profiler import ProfilerActivity, profile

    out = {}
    for stage in STAGES[:3]:
        mod = _Stage(model, stage)
        with torch.inference_mode():
            mod(*inputs[stage])
            with profile(activities=[ProfilerActivity.CPU]) as prof:
                mod(*inputs[stage])
        events = sorted(prof.key_averages(), key=lambda e: e.self_cpu_time_total, reverse=True)
        total = sum(e.self_cpu_time_total for e in events) or 1
        out[stage] = [[e.key, e.self_cpu_time_total / 1e6, e.self_cpu_time_total / total] for e in events[:top]]
    return out


def rewritten(model: nn.Module, inputs: dict[str, tuple], rewrite: str) -> tuple[nn.Module, dict[str, tuple], float]:
    """A copy of ``model`` with ``rewrite``'s parts (``fold``, ``channels_last``, joined by ``+``)
    applied to its backbone, the stage inputs it takes, and the largest difference of its
    backbone's outputs from ``model``'s (float32), relative to each feature map's largest value."""
    import copy

    from hyp2former.modeling.inference_copy import fold_batchnorm

    out = copy.copy(model)  # the other stages' modules shared; the backbone replaced below
    backbone = model.backbone
    x = inputs["backbone"][0]
    for part in rewrite.split("+"):
        if part == "fold":
            backbone, _ = fold_batchnorm(backbone)
        elif part == "channels_last":
            backbone = copy.deepcopy(backbone).to(memory_format=torch.channels_last)
            x = x.contiguous(memory_format=torch.channels_last)
    out.__dict__["_modules"] = dict(model._modules, backbone=backbone)
    with torch.inference_mode():
        want, got = model.backbone(inputs["backbone"][0]), backbone(x)
    diff = max(float((want[k] - got[k]).abs().max() / want[k].abs().max().clamp_min(1e-12)) for k in want)
    return out, {**inputs, "backbone": (x,)}, diff


def _against_rate(t: dict[str, float], macs: dict[str, float], rate: float) -> dict:
    """One variant's stage seconds ``t`` against the machine's ``rate`` (multiply-adds/s):
    total, floor, × floor and each stage's efficiency."""
    total_s, floor = sum(t.values()), sum(macs.values()) * 1e9 / rate
    return {"seconds": t, "total_s": total_s, "floor_s": floor, "x_floor": total_s / floor,
            "efficiency": {s: (macs[s] * 1e9 / t[s] / rate) if t[s] else None for s in STAGES}}


def main() -> int:
    args = parser().parse_args()
    print(cpu_line(), flush=True)
    measured = {p: matmul_rate(args.matmul, DTYPES[p], max(3, args.reps)) for p in args.precision}
    rates = {p: r for p, (r, _) in measured.items()}
    print(f"machine: matrix products, torch {torch.__version__}, {torch.get_num_threads()} threads: "
          + ", ".join(f"{p} {r / 1e9:.1f} G multiply-adds/s ({n}²)" for p, (r, n) in measured.items()), flush=True)
    results = {}
    built: dict[str, tuple] = {}
    for name in args.models:
        h, w = MODELS[name]
        key = name.split("_")[0]
        if key not in built:
            built[key] = build(name)
        model, _ = built[key]
        g = torch.Generator().manual_seed(0)
        image = torch.randint(0, 256, (3, h, w), dtype=torch.uint8, generator=g)
        inputs = stage_inputs(model, image)
        macs = count(model, inputs)
        total = sum(macs.values())
        res = {"macs_g": macs, "total_macs_g": total, "precision": {}}
        variants = list(args.precision) + (["float32+compile"] if args.compile else [])
        turns: dict[str, dict] = {}
        if args.rewrites:  # float32 and each rewrite, timed in turns (time_interleaved)
            others = {f"float32+{r}": rewritten(model, inputs, r) for r in args.rewrites}
            turns = time_interleaved({"float32": (model, inputs), **{k: v[:2] for k, v in others.items()}},
                                     args.reps)
            variants += list(others)
        for p in variants:
            compile_s: dict[str, float] = {}
            if p in turns:
                res["precision"][p] = _against_rate(turns[p], macs, rates["float32"])
                if p != "float32":
                    res["precision"][p]["max_rel_diff_backbone"] = others[p][2]
                continue
            if p == "float32+compile":
                t = time_stages(model, inputs, args.reps, torch.float32, compiled=True, compile_s=compile_s)
                res["precision"][p] = _against_rate(t, macs, rates["float32"]) | {"compile_s": compile_s}
                continue
            slow = p != "float32" and "float32" in rates and rates[p] < 0.1 * rates["float32"] and key == "r50"
            if slow and args.slow_bfloat16:
                print(f"{name}: {p} matrix products run at {rates[p] / 1e9:.1f} G/s here: timing one call of each "
                      f"stage, no warm-up (minutes)", flush=True)
            elif slow:
                # no bfloat16 matrix unit (e.g. AVX2 only): a slow path, minutes per R50 forward
                print(f"{name}: {p} matrix products run at {rates[p] / 1e9:.1f} G/s here, under a tenth of "
                      f"float32's: its R50 stages are not timed (the zoo model's are)", flush=True)
                continue
            t = time_stages(model, inputs, 1 if slow else args.reps, DTYPES[p], warmup=not slow)
            res["precision"][p] = _against_rate(t, macs, rates[p])
        if args.profile:
            res["profile"] = profile_stages(model, inputs)
        results[name] = res
        print(f"\n{name} ({h}×{w}): {total:.1f} G multiply-adds "
              + " / ".join(f"{s} {macs[s]:.1f}" for s in STAGES), flush=True)
        print(f"{'variant':26s} {'stage':20s} {'G MACs':>8s} {'seconds':>8s} {'efficiency':>10s}")
        for p, r in res["precision"].items():
            for s in STAGES:
                e = r["efficiency"][s]
                print(f"{p:26s} {s:20s} {macs[s]:8.2f} {r['seconds'][s]:8.3f} "
                      f"{'' if e is None else f'{100 * e:9.1f}%'}")
            print(f"{p:26s} {'forward':20s} {total:8.2f} {r['total_s']:8.3f}   floor {r['floor_s']:.3f} s, "
                  f"{r['x_floor']:.2f}× floor")
            if "max_rel_diff_backbone" in r:
                print(f"{'':26s} backbone outputs against float32's: largest difference "
                      f"{r['max_rel_diff_backbone']:.1e} of the largest value")
            if r.get("compile_s"):
                print(f"{'':16s} compile (first call) s: "
                      + ", ".join(f"{k} {v:.1f}" for k, v in r["compile_s"].items()))
        for stage, ops in res.get("profile", {}).items():
            print(f"  float32 {stage}, own CPU time: " + "; ".join(f"{op} {100 * share:.0f} %" for op, _, share in ops))
    write_json(args.json, {"cpu": cpu_line(), "matmul": {p: n for p, (_, n) in measured.items()},
                           "rates_macs_per_s": rates, "reps": args.reps,
                           "models": results})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
