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

import thread_policy  # noqa: F401  (first: the OpenMP wait policy, before torch loads)

import hyp2former.quiet  # noqa: F401  (before detectron2: fvcore's import-time notices)

from hyp2former.engine.launch import launch
from hyp2former.engine.train_cli import main, parse_args
from hyp2former.user_errors import run_tool, take_debug_flag

if __name__ == "__main__":
    debug = take_debug_flag()  # --debug / HYP2FORMER_DEBUG=1: tracebacks of bad-input errors too
    args = parse_args()
    raise SystemExit(run_tool(lambda: launch(main, args.num_gpus, num_machines=args.num_machines,
                                             machine_rank=args.machine_rank, dist_url=args.dist_url, args=(args,)),
                              debug=debug))
