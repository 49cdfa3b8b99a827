"""Package a finished training run as a model-zoo entry (fp16 weights + provenance).

    python tools/package_zoo_model.py --run output/shapes_ow/mask2former_mnv2 \
        --name shapes_ow/mask2former_mnv2 --command "python tools/train_net.py --config-file ..." \
        --mode all_remaining --threshold-record docs/paper_tables/tuning/zoo_..._object_threshold.json \
        [--top-k-record docs/paper_tables/tuning/zoo_..._top_k.json | --scope-record docs/tradeoff/scope_choice.json]
        [--threads 1 --concurrent-runs 2] \
        [--test-datasets shapes_ow_val_closed]
    python tools/package_zoo_model.py --name NAME --settings-only --mode ... --threshold-record ...

Writes ``hyp2former/model_zoo/checkpoints/<name with / as __>/`` with ``config.yaml`` (the run's
full config with the inference settings chosen on ``val_open_tune``, see
:mod:`hyp2former.model_zoo.settings`), ``model_final_fp16.pth``, ``log.txt``, ``metrics.json``,
``train_info.json`` (command, commit, iterations, wall time, hardware, threads, final PQ, the
inference settings and their records) and ``regression.json`` (the regression gate's reports on a
fixed subset, :mod:`hyp2former.model_zoo.regression`). ``--settings-only`` rewrites the settings,
``train_info.json``'s ``inference_settings`` and ``regression.json`` of a packaged model.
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

from hyp2former_eval.command import command_parser, run_command


def cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def parser() -> argparse.ArgumentParser:
    ap = command_parser("python tools/package_zoo_model.py", __doc__)
    ap.add_argument("--run", help="OUTPUT_DIR of the finished run")
    ap.add_argument("--name", required=True, help="zoo name, e.g. shapes_ow/mask2former_mnv2")
    ap.add_argument("--command", help="the exact training command")
    ap.add_argument("--commit", default="", help="the code's commit the run trained with")
    ap.add_argument("--threads", type=int, default=1, help="torch threads of the training run")
    ap.add_argument("--concurrent-runs", type=int, default=1, help="training runs that shared the machine")
    ap.add_argument("--mode", required=True, choices=("closed", "all_remaining", "hierarchy"),
                    help="the mining mode the model ships with")
    ap.add_argument("--threshold-record", help="tools/tune_mining.py record of the object threshold")
    ap.add_argument("--top-k-record", help="tools/tune_mining.py record of K (hierarchy mode)")
    ap.add_argument("--scope-record", help="tools/tradeoff.py's scope_choice.json: MINING.TOP_K_SCOPE and its K "
                                           "(hierarchy mode; instead of --top-k-record)")
    ap.add_argument("--hardware", default="",
                    help="the training machine (default: this machine's cores and CPU model, for packaging "
                         "on the machine that trained)")
    ap.add_argument("--test-datasets", default="",
                    help="comma-separated DATASETS.TEST of the zoo config (default: the run's), the split "
                         "that --eval-only reports")
    ap.add_argument("--settings-only", action="store_true",
                    help="only rewrite the inference settings (and regression.json) of a packaged model")
    return ap


def _main(args: argparse.Namespace) -> int:
    import torch

    from ..model_zoo import load_config
    from ..model_zoo.paths import ROOT as ZOO
    from ..model_zoo.settings import settings_from_records, write_zoo_config
    from .protocol import run_weights

    dest = ZOO / args.name.replace("/", "__")
    settings = settings_from_records(args.mode, args.threshold_record, args.top_k_record, args.scope_record)
    if args.settings_only:
        cfg = load_config(str(dest / "config.yaml"))
        write_zoo_config(cfg, dest / "config.yaml", args.name, settings)
        info = json.loads((dest / "train_info.json").read_text())
        info["inference_settings"] = settings
        (dest / "train_info.json").write_text(json.dumps(info, indent=2) + "\n")
        write_regression(args.name)
        return 0
    if not args.run or not args.command:
        parser().error("--run and --command are required unless --settings-only")
    run = Path(args.run)
    dest.mkdir(parents=True, exist_ok=True)

    # A training output folder, or a published paper-tables record (fp16 weights, train_metrics.json).
    weights = run_weights(run)
    train_metrics = run / "train_metrics.json" if (run / "train_metrics.json").is_file() else run / "metrics.json"
    ckpt = torch.load(weights, map_location="cpu", weights_only=False)
    state = {k: (v.half() if v.is_floating_point() else v) for k, v in ckpt["model"].items()}
    torch.save({"model": state}, dest / "model_final_fp16.pth")
    # The saved config names the run's output folder; the zoo copy is relocatable.
    cfg = load_config(str(run / "config.yaml"))
    cfg.defrost()
    cfg.OUTPUT_DIR = f"output/zoo/{dest.name}"
    if args.test_datasets:
        cfg.DATASETS.TEST = tuple(args.test_datasets.split(","))
    write_zoo_config(cfg, dest / "config.yaml", args.name, settings)
    shutil.copy(run / "log.txt", dest / "log.txt")
    shutil.copy(train_metrics, dest / "metrics.json")

    log = (run / "log.txt").read_text()
    total = re.findall(r"Total training time: (\S+)", log)
    speed = re.findall(r"Overall training speed: (\d+) iterations in \S+ \(([\d.]+) s / it\)", log)
    span, starts = training_time(log)
    metrics = [json.loads(x) for x in train_metrics.read_text().splitlines() if x.strip()]
    final_pq = {k.split("/", 1)[1]: v for k, v in metrics[-1].items() if k.startswith("panoptic_seg/")}
    # A full checkpoint knows its iteration; fp16 record weights do not, their training metrics do.
    iterations = ckpt["iteration"] + 1 if "iteration" in ckpt else max(int(m.get("iteration", 0)) for m in metrics)
    info = {
        "command": args.command,
        "commit": args.commit,
        "dataset": ", ".join(cfg.DATASETS.TRAIN),
        "seed": cfg.SEED,
        "iterations": iterations,
        "wall_time": span,
        "wall_time_last_segment": total[-1] if total else None,
        "segments": len(starts),
        "s_per_iter": float(speed[-1][1]) if speed else None,
        "hardware": args.hardware or f"{os.cpu_count()} CPU cores ({cpu_name()}), no GPU",
        "threads": args.threads,
        "concurrent_runs": args.concurrent_runs,
        "torch": torch.__version__,
        "final_eval_in_training_log": final_pq,
        "weights_bytes": (dest / "model_final_fp16.pth").stat().st_size,
        "inference_settings": settings,
    }
    (dest / "train_info.json").write_text(json.dumps(info, indent=2) + "\n")
    print(json.dumps(info, indent=2))
    write_regression(args.name)
    return 0


def training_time(log: str) -> tuple[str | None, list[str]]:
    """The training's wall time in a (possibly resumed) log: the sum over its segments of the
    time from "Starting training" to the segment's last log line; and the segments' starts."""
    fmt = "%m/%d %H:%M:%S"
    stamp = re.compile(r"^\[(\d\d/\d\d \d\d:\d\d:\d\d)\] (.*)$", flags=re.M)
    starts, total, first, last = [], None, None, None
    for m in stamp.finditer(log):
        t = datetime.strptime(m.group(1), fmt)
        if m.group(2).startswith("d2.engine.train_loop INFO: Starting training"):
            if first is not None:
                total = (total or t - t) + (last - first)
            starts.append(m.group(1))
            first = t
        last = t
    if first is not None:
        total = (total or last - last) + (last - first)
    return (None if total is None else str(total)), starts


def write_regression(name: str) -> None:
    """The regression gate's stored reports on the subset (tests/test_zoo_regression.py compares
    against them) and the zoo's results on the whole splits (``results.json``)."""
    import tempfile

    from ..model_zoo.regression import write_stored_reports

    for full in (False, True):
        with tempfile.TemporaryDirectory() as tmp:
            print(f"wrote {write_stored_reports(name, tmp, full)}", flush=True)


def main(argv: list[str] | None = None) -> int:
    """``python tools/package_zoo_model.py``: the exit status (bad input: one ``error:`` line, status 2)."""
    return run_command(parser(), _main, argv)
