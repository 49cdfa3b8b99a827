#!/usr/bin/env python
"""The GPU check: CUDA tests, AMP training and inference speed/memory, as one JSON.

    python benchmarks/gpu_check.py [--dry-run] [--json output/bench/gpu_check.json]

1. ``pytest -m cuda`` (the CUDA-marked tests).
2. ``--iters`` (200) AMP training iterations of the shapes recipe (``SOLVER.AMP.ENABLED``: fp16 +
   grad scaler on CUDA), seconds per iteration and the last losses.
3. Inference of the R50 Cityscapes configs at 1024×2048, batch 1, random weights: frames per
   second and peak GPU memory, for closed and hierarchy mining, Euclidean (c = 0) and
   hyperbolic (c = 0.1), beside the paper's 6.51 FPS / 6.21 GB (RTX 4060 Ti, Lost&Found).
4. The zoo model exported to ONNX and run by ONNX Runtime's CUDA provider (seconds per image,
   segments equal to the CPU provider's); skipped, and said so, where onnxruntime has no CUDA
   provider (the CPU wheel of ``requirements/pins.txt``; ``onnxruntime-gpu`` has it).

``--dry-run`` runs every stage on the CPU at toy sizes (2 iterations, a 64×128 image, one
timed call), to keep the script tested where no GPU is; its numbers mean nothing. The JSON
names the device.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

import torch  # noqa: E402

PAPER = {"fps": 6.51, "peak_memory_gb": 6.21, "gpu": "RTX 4060 Ti", "euclidean_fps": 6.35}


def device_name(device: str) -> str:
    if device.startswith("cuda"):
        return torch.cuda.get_device_name(0)
    return f"CPU ({platform.processor() or platform.machine()}, {os.cpu_count()} cores)"


def run_cuda_tests(dry: bool) -> dict:
    cmd = [sys.executable, "-m", "pytest", "-q", "-m", "cuda", "tests"]
    if dry:
        cmd += ["--collect-only"]
    start = time.perf_counter()
    r = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True)
    tail = r.stdout.strip().splitlines()[-1] if r.stdout.strip() else r.stderr[-300:]
    return {"command": " ".join(cmd[2:]), "returncode": r.returncode, "summary": tail,
            "seconds": round(time.perf_counter() - start, 1)}


def amp_training(device: str, iters: int, dry: bool) -> dict:
    import hyp2former
    from hyp2former.engine import Trainer

    opts = ["MODEL.DEVICE", device, "SOLVER.AMP.ENABLED", "True", "SOLVER.MAX_ITER", str(iters),
            "TEST.EVAL_PERIOD", "0", "SOLVER.CHECKPOINT_PERIOD", str(10 ** 9), "DATALOADER.NUM_WORKERS", "2",
            "OUTPUT_DIR", str(REPO / "output" / "gpu_check" / "train")]
    if dry:
        from hyp2former.data import register_shapes_ow
        from hyp2former.testing import TINY_PREFIX, TINY_SPEC, tiny_opts

        register_shapes_ow(TINY_PREFIX, root=REPO / "output" / "gpu_check" / "tiny_data", spec=TINY_SPEC)
        opts = tiny_opts() + opts
    cfg = hyp2former.load_config(str(REPO / "configs/shapes_ow/hyp2former_mnv2.yaml"), opts)
    cfg.freeze()
    trainer = Trainer(cfg)
    trainer.resume_or_load(resume=False)
    start = time.perf_counter()
    trainer.train()
    seconds = time.perf_counter() - start
    return {"iterations": iters, "precision": str(trainer._trainer.amp_dtype).replace("torch.", ""),
            "grad_scaler": trainer._trainer.grad_scaler is not None, "s_per_iter": round(seconds / iters, 4)}


def inference(device: str, dry: bool, reps: int) -> list[dict]:
    from detectron2.modeling import build_model

    import hyp2former

    h, w = (64, 128) if dry else (1024, 2048)
    rows = []
    for cfg_file, label in (("configs/cityscapes/hyp2former_R50_h4_c0.yaml", "euclidean (c = 0)"),
                            ("configs/cityscapes/hyp2former_R50_h4.yaml", "hyperbolic (c = 0.1)")):
        for mode in ("closed", "hierarchy"):
            cfg = hyp2former.load_config(str(REPO / cfg_file), ["MODEL.DEVICE", device,
                                                                 "MODEL.HYP2FORMER.MINING.MODE", mode])
            model = build_model(cfg).eval()
            image = torch.randint(0, 255, (3, h, w), dtype=torch.uint8)
            inputs = [{"image": image, "height": h, "width": w}]
            with torch.inference_mode():
                model(inputs)  # warm-up
                if device.startswith("cuda"):
                    torch.cuda.synchronize()
                    torch.cuda.reset_peak_memory_stats()
                start = time.perf_counter()
                for _ in range(reps):
                    model(inputs)
                if device.startswith("cuda"):
                    torch.cuda.synchronize()
            seconds = (time.perf_counter() - start) / reps
            peak = torch.cuda.max_memory_allocated() / 2 ** 30 if device.startswith("cuda") else None
            rows.append({"config": cfg_file, "space": label, "mining": mode, "size": [h, w],
                         "fps": round(1 / seconds, 3), "peak_memory_gb": None if peak is None else round(peak, 3)})
            del model
    return rows


def onnxruntime_cuda(dry: bool, reps: int) -> dict:
    """The zoo model exported to ONNX, run by ONNX Runtime's CUDA provider on a ``val_open`` image:
    its time per image and whether its segments equal the CPU provider's. Skipped (and said so)
    where onnxruntime has no CUDA provider (``pip install onnxruntime-gpu`` adds it)."""
    try:
        import onnxruntime as ort
    except ImportError:
        return {"skipped": "onnxruntime is not installed (pip install 'hyp2former[deploy]')"}
    available = ort.get_available_providers()
    if "CUDAExecutionProvider" not in available:
        return {"skipped": f"onnxruntime {ort.__version__} has no CUDAExecutionProvider here (providers: {available}); "
                           "pip install onnxruntime-gpu adds it"}
    import tempfile

    import cv2
    from detectron2.data import DatasetCatalog, MetadataCatalog

    import hyp2former
    from hyp2former.export import export_model
    from hyp2former_runtime import PanopticRuntime

    name = "shapes_ow/hyp2former_mnv2"
    cfg = hyp2former.model_zoo.get_config(name)
    model = hyp2former.model_zoo.get(name)
    image = cv2.imread(DatasetCatalog.get("shapes_ow_val_open")[0]["file_name"])
    with tempfile.TemporaryDirectory() as tmp:
        export_model(model, cfg, MetadataCatalog.get(cfg.DATASETS.TEST[0]), tmp, "onnx")
        cpu = PanopticRuntime(tmp)(image)
        gpu_rt = PanopticRuntime(tmp, providers=["CUDAExecutionProvider", "CPUExecutionProvider"])
        gpu = gpu_rt(image)  # warm-up
        start = time.perf_counter()
        for _ in range(reps):
            gpu = gpu_rt(image)
        seconds = (time.perf_counter() - start) / reps
    keys = ("id", "category_id", "query")
    same = [tuple(x[k] for k in keys) for x in cpu["segments_info"]] == [tuple(x[k] for k in keys)
                                                                          for x in gpu["segments_info"]]
    return {"model": name, "providers": gpu_rt.backend.providers, "seconds_per_image": round(seconds, 5),
            "segments_equal_cpu": same, "pixels_equal_cpu": float((cpu["panoptic_seg"] == gpu["panoptic_seg"]).mean())}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dry-run", action="store_true", help="CPU, toy sizes: checks the script, not the GPU")
    ap.add_argument("--iters", type=int, default=200)
    ap.add_argument("--reps", type=int, default=10)
    ap.add_argument("--json", default=str(REPO / "output" / "bench" / "gpu_check.json"))
    args = ap.parse_args()
    dry = args.dry_run
    device = "cpu" if dry else "cuda"
    if not dry and not torch.cuda.is_available():
        print("no CUDA GPU here: use --dry-run to check the script on the CPU", file=sys.stderr)
        return 2
    os.environ.setdefault("DETECTRON2_DATASETS", str(REPO / "datasets"))
    out = {"device": device_name(device), "dry_run": dry, "torch": torch.__version__, "paper": PAPER}
    t0 = time.perf_counter()
    out["cuda_tests"] = run_cuda_tests(dry)
    print(f"[gpu-check] cuda tests: {out['cuda_tests']['summary']}", flush=True)
    out["amp_training"] = amp_training(device, 2 if dry else args.iters, dry)
    print(f"[gpu-check] AMP training: {out['amp_training']}", flush=True)
    out["inference"] = inference(device, dry, 1 if dry else args.reps)
    for r in out["inference"]:
        print(f"[gpu-check] {r['space']:22s} {r['mining']:9s} {r['fps']:8.3f} FPS  peak {r['peak_memory_gb']} GB")
    out["onnxruntime_cuda"] = onnxruntime_cuda(dry, 1 if dry else args.reps)
    print(f"[gpu-check] ONNX Runtime CUDA: {out['onnxruntime_cuda']}", flush=True)
    out["seconds"] = round(time.perf_counter() - t0, 1)
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(out, indent=2))
    print(f"[gpu-check] wrote {args.json} ({out['seconds']} s)")
    return 0 if out["cuda_tests"]["returncode"] in (0, 5) else 1


if __name__ == "__main__":
    raise SystemExit(main())
