"""The command line of ``tools/train_net.py`` (detectron2's ``default_argument_parser`` and
``default_setup``; the trainer is :class:`~.trainer.Trainer`)."""

from __future__ import annotations

import os

from detectron2.config import get_cfg
from detectron2.engine import default_argument_parser, default_setup
from detectron2.evaluation import verify_results
from detectron2.utils import comm
from detectron2.utils.logger import setup_logger

from .. import jsonio
from ..config import add_hyp2former_config, config_file_path, merge_into
from ..data.catalog_check import require_registered
from ..model_zoo import load_checkpoint
from .trainer import Trainer

__all__ = ["main", "parse_args", "setup"]


def setup(args):
    """The frozen config of ``args`` (``--config-file``, a path or ``zoo://NAME``, then the opts)."""
    args.config_file = config_file_path(args.config_file)  # zoo://NAME -> zoo://NAME/config.yaml
    cfg = add_hyp2former_config(get_cfg())
    merge_into(cfg, args.config_file, args.opts)
    cfg.freeze()
    for key in ("TRAIN", "TEST"):  # before anything is built: a misspelt name, with the closest ones
        if key == "TEST" or not args.eval_only:
            for name in cfg.DATASETS[key]:
                require_registered(name, f"DATASETS.{key}")
    default_setup(cfg, args)
    # The project's own log lines (e.g. the open-set evaluator's table and protocol), like detectron2's.
    setup_logger(cfg.OUTPUT_DIR, distributed_rank=comm.get_rank(), name="hyp2former", abbrev_name="h2f")
    return cfg


def main(args):
    """Train (``--resume``: continue exactly), or with ``--eval-only`` evaluate ``MODEL.WEIGHTS``."""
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
    """detectron2's arguments, plus ``--num-processes`` (CPU processes)."""
    parser = default_argument_parser()
    parser.add_argument("--num-processes", type=int, default=0,
                        help="processes per machine (default: --num-gpus); CPU processes use gloo")
    args = parser.parse_args(argv)
    if args.num_processes:
        args.num_gpus = args.num_processes
    if args.dist_url.startswith("tcp://127.0.0.1") and args.num_machines == 1:
        args.dist_url = "auto"  # detectron2's default port may be taken: pick a free one
    return args
