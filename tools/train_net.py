#!/usr/bin/env python
"""Train and evaluate Hyp2Former (detectron2-style, thin).

    python tools/train_net.py --config-file configs/shapes_ow/mask2former_mnv2.yaml
    python tools/train_net.py --config-file ... --resume          # continue exactly from last_checkpoint
    python tools/train_net.py --config-file ... --eval-only MODEL.WEIGHTS path/to/model.pth
    python tools/train_net.py --config-file zoo://shapes_ow/hyp2former_mnv2 --eval-only  # a zoo model as shipped
    python tools/train_net.py --config-file ... SOLVER.AMP.ENABLED True   # bf16 on CPU, fp16 on CUDA
    python tools/train_net.py --config-file ... --num-gpus 2             # 2 processes (NCCL, or gloo on CPU)
    python tools/train_net.py --config-file ... --num-processes 2        # the same, said for a CPU
    python tools/train_net.py --config-file ... --num-machines 2 --machine-rank R --dist-url tcp://HOST:PORT

The trainer is :class:`hyp2former.engine.Trainer` (exact resume, mixed precision, named
non-finite losses).
"""

from __future__ import annotations

import os

import hyp2former.quiet  # noqa: F401  (before detectron2: fvcore's import-time notices)

from detectron2.engine import default_argument_parser, default_setup
from detectron2.evaluation import verify_results
from detectron2.utils import comm

import hyp2former
from hyp2former import jsonio
from hyp2former.config import config_file_path, merge_into
from hyp2former.engine import Trainer
from hyp2former.engine.launch import launch
from hyp2former.model_zoo import load_checkpoint


def setup(args):
    from detectron2.config import get_cfg

    args.config_file = config_file_path(args.config_file)  # zoo://NAME -> zoo://NAME/config.yaml
    cfg = hyp2former.add_hyp2former_config(get_cfg())
    merge_into(cfg, args.config_file, args.opts)
    cfg.freeze()
    default_setup(cfg, args)
    return cfg


def main(args):
    cfg = setup(args)
    if args.eval_only:
        model = Trainer.build_model(cfg)
        load_checkpoint(model, cfg.MODEL.WEIGHTS)
        res = Trainer.test(cfg, model)
        if comm.is_main_process():
            path = os.path.join(cfg.OUTPUT_DIR, "eval_metrics.json")
            with open(path, "w") as f:
                f.write(jsonio.dumps(res, indent=2))
            verify_results(cfg, res)
        return res
    trainer = Trainer(cfg)
    trainer.resume_or_load(resume=args.resume)
    return trainer.train()


def parse_args(argv: list[str] | None = None):
    parser = default_argument_parser()
    parser.add_argument("--num-processes", type=int, default=0,
                        help="processes per machine (default: --num-gpus); CPU processes use gloo")
    args = parser.parse_args(argv)
    if args.num_processes:
        args.num_gpus = args.num_processes
    if args.dist_url.startswith("tcp://127.0.0.1") and args.num_machines == 1:
        args.dist_url = "auto"  # detectron2's default port may be taken: pick a free one
    return args


if __name__ == "__main__":
    args = parse_args()
    launch(main, args.num_gpus, num_machines=args.num_machines, machine_rank=args.machine_rank,
           dist_url=args.dist_url, args=(args,))
