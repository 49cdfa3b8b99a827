#!/usr/bin/env python
"""Train and evaluate Hyp2Former (detectron2-style, thin).

    python tools/train_net.py --config-file configs/shapes_ow/mask2former_mnv2.yaml
    python tools/train_net.py --config-file ... --resume          # continue from last_checkpoint
    python tools/train_net.py --config-file ... --eval-only MODEL.WEIGHTS path/to/model.pth
"""

from __future__ import annotations

import json
import os

from detectron2.data import build_detection_test_loader, build_detection_train_loader
from detectron2.engine import DefaultTrainer, default_argument_parser, default_setup, launch
from detectron2.evaluation import verify_results
from detectron2.utils import comm

import hyp2former
from hyp2former.config import merge_into
from hyp2former.model_zoo import load_checkpoint


class Trainer(DefaultTrainer):
    """DefaultTrainer with Hyp2Former's builders; everything else is detectron2's."""

    @classmethod
    def build_train_loader(cls, cfg):
        return build_detection_train_loader(cfg, mapper=hyp2former.build_mapper(cfg, True))

    @classmethod
    def build_test_loader(cls, cfg, dataset_name):
        return build_detection_test_loader(cfg, dataset_name, mapper=hyp2former.build_mapper(cfg, False))

    @classmethod
    def build_evaluator(cls, cfg, dataset_name, output_folder=None):
        return hyp2former.build_evaluator(cfg, dataset_name, output_folder)

    @classmethod
    def build_optimizer(cls, cfg, model):
        return hyp2former.build_optimizer(cfg, model)


def setup(args):
    from detectron2.config import get_cfg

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
                json.dump(res, f, indent=2)
            verify_results(cfg, res)
        return res
    trainer = Trainer(cfg)
    trainer.resume_or_load(resume=args.resume)
    return trainer.train()


if __name__ == "__main__":
    args = default_argument_parser().parse_args()
    launch(main, args.num_gpus, num_machines=args.num_machines, machine_rank=args.machine_rank,
           dist_url=args.dist_url, args=(args,))
