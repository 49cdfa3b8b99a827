"""End to end: train a tiny model for 20 iterations with the real trainer, then evaluate."""

import json
from pathlib import Path

import pytest
import torch

from conftest import REPO, tiny_cfg


def _train_net():
    """The trainer and the command line behind ``tools/train_net.py``."""
    from types import SimpleNamespace

    from hyp2former.engine import train_cli
    from hyp2former.engine.trainer import Trainer

    return SimpleNamespace(Trainer=Trainer, main=train_cli.main, setup=train_cli.setup,
                           parse_args=train_cli.parse_args, parser=train_cli.parser)


def _cfg(out: Path, extra: list[str]):
    cfg = tiny_cfg(["OUTPUT_DIR", str(out), "SOLVER.CHECKPOINT_PERIOD", "10", "TEST.EVAL_PERIOD", "0",
                    "SOLVER.BASE_LR", "0.001", *extra])
    return cfg


def test_train_20_iterations_then_evaluate(tiny_root, tmp_path):
    tn = _train_net()
    cfg = _cfg(tmp_path, ["SOLVER.MAX_ITER", "20"])
    cfg.freeze()
    trainer = tn.Trainer(cfg)
    trainer.resume_or_load(resume=False)
    trainer.train()
    metrics = [json.loads(line) for line in (tmp_path / "metrics.json").read_text().splitlines()]
    losses = [m["total_loss"] for m in metrics if "total_loss" in m]
    assert losses and all(torch.isfinite(torch.tensor(losses)))
    # The final evaluation ran on val_closed and logged PQ/SQ/RQ for things, stuff and all.
    last = metrics[-1]
    for key in ("PQ", "SQ", "RQ", "PQ_th", "PQ_st"):
        assert f"panoptic_seg/{key}" in last
    assert (tmp_path / "model_final.pth").is_file()
    assert list(tmp_path.glob("events.out.tfevents.*"))


def test_resume_continues_from_the_last_checkpoint(tiny_root, tmp_path):
    tn = _train_net()
    cfg = _cfg(tmp_path, ["SOLVER.MAX_ITER", "10", "TEST.EVAL_PERIOD", "0"])
    cfg.freeze()
    trainer = tn.Trainer(cfg)
    trainer.resume_or_load(resume=False)
    trainer.train()
    assert (tmp_path / "last_checkpoint").read_text().strip() == "model_final.pth"
    # "Crash" after iteration 10; a longer run resumes at 10 with the saved weights.
    cfg2 = _cfg(tmp_path, ["SOLVER.MAX_ITER", "12"])
    cfg2.freeze()
    t2 = tn.Trainer(cfg2)
    t2.resume_or_load(resume=True)
    assert t2.start_iter == 10
    w1 = torch.load(tmp_path / "model_final.pth", weights_only=False)["model"]
    for k, v in t2.model.state_dict().items():
        if k in w1:
            assert torch.equal(v, w1[k]), k


def test_eval_only_writes_metrics(tiny_root, tmp_path):
    tn = _train_net()
    import argparse

    args = argparse.Namespace(
        config_file=str(REPO / "configs/shapes_ow/mask2former_mnv2.yaml"), eval_only=True,
        resume=False, num_gpus=1, opts=[
            *tiny_cfg_opts(tmp_path),
        ],
    )
    res = tn.main(args)
    assert set(res["panoptic_seg"]) >= {"PQ", "SQ", "RQ", "PQ_th", "PQ_st"}
    assert (tmp_path / "eval_metrics.json").is_file()


def test_training_writes_its_last_evaluation_as_eval_only_does(tiny_root, tmp_path):
    """``tools/train_net.py`` without ``--eval-only``: the evaluation at the end of training goes
    to ``OUTPUT_DIR/eval_metrics.json``, the values ``metrics.json`` logs for it."""
    import argparse

    tn = _train_net()
    args = argparse.Namespace(config_file=str(REPO / "configs/shapes_ow/mask2former_mnv2.yaml"), eval_only=False,
                              resume=False, num_gpus=1, opts=[*tiny_cfg_opts(tmp_path), "SOLVER.MAX_ITER", "2",
                                                              "TEST.EVAL_PERIOD", "0"])
    res = tn.main(args)
    written = json.loads((tmp_path / "eval_metrics.json").read_text())
    assert set(written["panoptic_seg"]) >= {"PQ", "SQ", "RQ"}
    assert written["panoptic_seg"]["PQ"] == res["panoptic_seg"]["PQ"]
    last = [json.loads(line) for line in (tmp_path / "metrics.json").read_text().splitlines()][-1]
    assert last["panoptic_seg/PQ"] == pytest.approx(written["panoptic_seg"]["PQ"])


def tiny_cfg_opts(out: Path) -> list[str]:
    from conftest import tiny_opts

    return tiny_opts(str(out)) + ["MODEL.WEIGHTS", ""]


@pytest.mark.parametrize("bad", ["MODEL.MASK_FORMER.NOT_A_KEY"])
def test_train_net_rejects_unknown_keys(bad, tmp_path):
    import argparse

    tn = _train_net()
    args = argparse.Namespace(config_file=str(REPO / "configs/shapes_ow/mask2former_mnv2.yaml"),
                              eval_only=True, resume=False, num_gpus=1, opts=[bad, "1"])
    with pytest.raises(KeyError, match="add_hyp2former_config"):
        tn.setup(args)
