#!/usr/bin/env python
"""Package a finished training run as a model-zoo entry (fp16 weights + provenance).

    python tools/package_zoo_model.py --run output/shapes_ow/mask2former_mnv2 \
        --name shapes_ow/mask2former_mnv2 --command "python tools/train_net.py --config-file ..."

Writes ``hyp2former/model_zoo/checkpoints/<name with / as __>/`` with ``config.yaml`` (the run's
full config, as detectron2 saved it), ``model_final_fp16.pth``, ``log.txt``, ``metrics.json``
``train_info.json`` (command, iterations, wall time, hardware, final PQ) and ``regression.json``
(the regression gate's reports on a fixed subset, :mod:`hyp2former.model_zoo.regression`).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import shutil
from datetime import datetime
from pathlib import Path

import torch

ZOO = Path(__file__).resolve().parent.parent / "hyp2former" / "model_zoo" / "checkpoints"


def cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", required=True, help="OUTPUT_DIR of the finished run")
    ap.add_argument("--name", required=True, help="zoo name, e.g. shapes_ow/mask2former_mnv2")
    ap.add_argument("--command", required=True, help="the exact training command")
    ap.add_argument("--note", default="", help="anything else about the run (interruptions, sharing the CPU)")
    args = ap.parse_args()
    run = Path(args.run)
    dest = ZOO / args.name.replace("/", "__")
    dest.mkdir(parents=True, exist_ok=True)

    ckpt = torch.load(run / "model_final.pth", map_location="cpu", weights_only=False)
    state = {k: (v.half() if v.is_floating_point() else v) for k, v in ckpt["model"].items()}
    torch.save({"model": state}, dest / "model_final_fp16.pth")
    # The saved config names the run's output folder; the zoo copy is relocatable.
    cfg_text = (run / "config.yaml").read_text()
    cfg_text = re.sub(r"^OUTPUT_DIR: .*$", f"OUTPUT_DIR: output/zoo/{dest.name}", cfg_text, flags=re.M)
    cfg_text = re.sub(r"^  WEIGHTS: .*$", "  WEIGHTS: ''", cfg_text, flags=re.M)
    (dest / "config.yaml").write_text(cfg_text)
    shutil.copy(run / "log.txt", dest / "log.txt")
    shutil.copy(run / "metrics.json", dest / "metrics.json")

    log = (run / "log.txt").read_text()
    total = re.findall(r"Total training time: (\S+)", log)
    speed = re.findall(r"Overall training speed: (\d+) iterations in \S+ \(([\d.]+) s / it\)", log)
    stamps = re.findall(r"^\[(\d\d/\d\d \d\d:\d\d:\d\d)\]", log, flags=re.M)
    starts = re.findall(r"^\[(\d\d/\d\d \d\d:\d\d:\d\d)\] d2.engine.train_loop INFO: Starting training", log,
                        flags=re.M)
    span = None
    if starts and stamps:
        fmt = "%m/%d %H:%M:%S"
        span = str(datetime.strptime(stamps[-1], fmt) - datetime.strptime(starts[0], fmt))
    metrics = [json.loads(x) for x in (run / "metrics.json").read_text().splitlines() if x.strip()]
    final_pq = {k.split("/", 1)[1]: v for k, v in metrics[-1].items() if k.startswith("panoptic_seg/")}
    info = {
        "command": args.command,
        "iterations": ckpt.get("iteration", -1) + 1,
        "wall_time": span,
        "wall_time_last_segment": total[-1] if total else None,
        "segments": len(starts),
        "note": args.note,
        "s_per_iter": float(speed[-1][1]) if speed else None,
        "hardware": f"{os.cpu_count()} CPU cores ({cpu_name()}), no GPU",
        "torch": torch.__version__,
        "final_eval_in_training_log": final_pq,
        "weights_bytes": (dest / "model_final_fp16.pth").stat().st_size,
    }
    (dest / "train_info.json").write_text(json.dumps(info, indent=2) + "\n")
    print(json.dumps(info, indent=2))
    # The regression gate's stored reports (tests/test_zoo_regression.py compares against them).
    import tempfile

    import hyp2former  # noqa: F401  (registers the model and datasets)
    from hyp2former.model_zoo.regression import write_stored_reports

    with tempfile.TemporaryDirectory() as tmp:
        print(f"wrote {write_stored_reports(args.name, tmp)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
