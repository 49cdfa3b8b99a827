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

The command line takes detectron2's ``default_argument_parser`` arguments (declared here, so that
``--help`` answers before torch loads; ``tests/test_commands.py`` holds them equal to detectron2's),
plus ``--num-processes`` and ``--debug``; then ``default_setup``; the trainer is
:class:`~.trainer.Trainer`.
"""

from __future__ import annotations

import argparse
import os
import sys

from hyp2former_eval.command import command_parser, run_command

from .. import jsonio

__all__ = ["main", "parse_args", "parser", "setup"]


def setup(args):
    """The frozen config of ``args`` (``--config-file``, a path or ``zoo://NAME``, then the opts)."""
    from detectron2.engine import default_setup
    from detectron2.utils import comm
    from detectron2.utils.logger import setup_logger

    from ..config import config_file_path
    from ..data.core.catalog_check import require_registered
    from ..model_zoo import load_config

    args.config_file = config_file_path(args.config_file)  # zoo://NAME -> zoo://NAME/config.yaml
    # a resumed run starts from its own last checkpoint: its MODEL.WEIGHTS need not exist
    cfg = load_config(args.config_file, args.opts, weights_must_exist=args.eval_only or not args.resume)
    cfg.freeze()
    for key in ("TRAIN", "TEST"):  # before anything is built: a misspelt name, with the closest ones
        if key == "TEST" or not args.eval_only:
            for name in cfg.DATASETS[key]:
                require_registered(name, f"DATASETS.{key}")
    default_setup(cfg, args)
    # The project's own log lines (e.g. the open-set evaluator's table and protocol), like detectron2's.
    setup_logger(cfg.OUTPUT_DIR, distributed_rank=comm.get_rank(), name="hyp2former", abbrev_name="h2f")
    return cfg


def main(args: argparse.Namespace | list[str] | None = None):
    """``python tools/train_net.py``: with a command line ``args`` (a list, default ``sys.argv``)
    parse it and launch the processes (the exit status; bad input: one ``error:`` line, status
    2); with parsed ``args`` (detectron2's convention, what ``launch`` calls in each process)
    train (``--resume``: continue exactly), or with ``--eval-only`` evaluate ``MODEL.WEIGHTS``.
    Either way the last evaluation's results (``DATASETS.TEST``) go to ``OUTPUT_DIR/eval_metrics.json``."""
    if not isinstance(args, argparse.Namespace):
        return run_command(parser(), _launch, args)
    from detectron2.evaluation import verify_results
    from detectron2.utils import comm

    from ..model_zoo import load_checkpoint
    from .trainer import Trainer

    cfg = setup(args)
    if args.eval_only:
        model = Trainer.build_model(cfg)
        load_checkpoint(model, cfg.MODEL.WEIGHTS)
        res = Trainer.test(cfg, model)
        if comm.is_main_process():
            _write_metrics(cfg, res)
            verify_results(cfg, res)
        return res
    trainer = Trainer(cfg)
    trainer.resume_or_load(resume=args.resume)
    res = trainer.train()
    if res and comm.is_main_process():  # the evaluation at the end of training, as --eval-only writes it
        _write_metrics(cfg, res)
    return res


def _write_metrics(cfg, res: dict) -> None:
    """``OUTPUT_DIR/eval_metrics.json``: the results of an evaluation (per dataset)."""
    with open(os.path.join(cfg.OUTPUT_DIR, "eval_metrics.json"), "w") as f:
        f.write(jsonio.dumps(res, indent=2))


def detectron2_arguments(ap: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """The arguments of detectron2's ``default_argument_parser()`` (v0.6), on ``ap``."""
    ap.add_argument("--config-file", default="", metavar="FILE", help="path to config file")
    ap.add_argument("--resume", action="store_true",
                    help="whether to attempt to resume from the checkpoint directory (see "
                         "DefaultTrainer.resume_or_load())")
    ap.add_argument("--eval-only", action="store_true", help="perform evaluation only")
    ap.add_argument("--num-gpus", type=int, default=1, help="number of gpus *per machine*")
    ap.add_argument("--num-machines", type=int, default=1, help="total number of machines")
    ap.add_argument("--machine-rank", type=int, default=0, help="the rank of this machine (unique per machine)")
    # detectron2's default port: fixed per user, in [2^15 + 2^14, 2^16)
    port = 2**15 + 2**14 + hash(os.getuid() if sys.platform != "win32" else 1) % 2**14
    ap.add_argument("--dist-url", default=f"tcp://127.0.0.1:{port}",
                    help="initialization URL for pytorch distributed backend")
    ap.add_argument("opts", default=None, nargs=argparse.REMAINDER,
                    help='modify config options at the end of the command: space-separated "PATH.KEY VALUE" pairs')
    return ap


def parser() -> argparse.ArgumentParser:
    """detectron2's arguments, plus ``--num-processes`` (CPU processes) and ``--debug``."""
    ap = detectron2_arguments(command_parser("python tools/train_net.py", __doc__))
    ap.add_argument("--num-processes", type=int, default=0,
                    help="processes per machine (default: --num-gpus); CPU processes use gloo")
    return ap


def _launch(args: argparse.Namespace) -> int:
    from .launch import launch

    args = _resolve(args)
    launch(main, args.num_gpus, num_machines=args.num_machines, machine_rank=args.machine_rank,
           dist_url=args.dist_url, args=(args,))
    return 0


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """The parsed command line (``--num-processes`` and the local ``--dist-url`` resolved)."""
    return _resolve(parser().parse_args(argv))


def _resolve(args: argparse.Namespace) -> argparse.Namespace:
    if args.num_processes:
        args.num_gpus = args.num_processes
    if args.dist_url.startswith("tcp://127.0.0.1") and args.num_machines == 1:
        args.dist_url = "auto"  # detectron2's default port may be taken: pick a free one
    return args
