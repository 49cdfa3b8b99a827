"""Mixed precision on CPU (bf16 autocast) and named non-finite losses."""

from __future__ import annotations

import pytest
import torch

from conftest import tiny_cfg, two_segment_instances
from hyp2former.engine import StepTrainer, amp_settings


def _batch():
    inst = two_segment_instances()
    g = torch.Generator().manual_seed(0)
    return [{"image": torch.randint(0, 255, (3, 64, 64), dtype=torch.uint8, generator=g), "instances": inst}]


def _model(base="configs/shapes_ow/hyp2former_mnv2.yaml"):
    from detectron2.modeling import build_model

    torch.manual_seed(0)
    return build_model(tiny_cfg(["MODEL.HYP2FORMER.EMBED_HEAD.DIM", "8"], base=base)).train()


@pytest.mark.parametrize("base", ["configs/shapes_ow/mask2former_mnv2.yaml", "configs/shapes_ow/hyp2former_mnv2.yaml"])
def test_bf16_step_is_finite_and_close_to_fp32(tiny_root, base):
    model = _model(base)
    batch = _batch()
    torch.manual_seed(1)
    fp32 = model(batch)
    torch.manual_seed(1)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        bf16 = model(batch)
    assert fp32.keys() == bf16.keys()
    for k in fp32:
        assert torch.isfinite(bf16[k]), k
        assert bf16[k].dtype == torch.float32, k  # the losses are fp32 islands
    total32, total16 = sum(fp32.values()), sum(bf16.values())
    assert abs(total16.item() - total32.item()) <= 0.05 * abs(total32.item())
    total16.backward()
    assert all(torch.isfinite(p.grad).all() for p in model.parameters() if p.grad is not None)


def test_amp_settings_follow_the_device(tiny_root):
    cfg = tiny_cfg(["SOLVER.AMP.ENABLED", "True"])
    assert amp_settings(cfg) == (True, torch.bfloat16, False)
    cfg.MODEL.DEVICE = "cuda"
    assert amp_settings(cfg) == (True, torch.float16, True)
    cfg.SOLVER.AMP.PRECISION = "bfloat16"
    assert amp_settings(cfg) == (True, torch.bfloat16, False)
    cfg.MODEL.DEVICE = "cpu"
    cfg.SOLVER.AMP.PRECISION = "float16"
    with pytest.raises(ValueError, match="float16 needs MODEL.DEVICE cuda"):
        amp_settings(cfg)


def test_non_finite_loss_stops_training_naming_the_term_and_iteration(tiny_root):
    from detectron2.utils.events import EventStorage

    model = _model()
    with torch.no_grad():
        model.hyperbolic.proxies.tangent.fill_(float("nan"))
    opt = torch.optim.SGD(model.parameters(), lr=0.0)
    trainer = StepTrainer(model, [_batch()] * 3, opt, seed=0, amp=(True, torch.bfloat16, False))
    trainer.iter = 7
    with EventStorage(7), pytest.raises(FloatingPointError) as err:
        trainer.run_step()
    msg = str(err.value)
    assert "iteration 7" in msg and "loss_hyp" in msg and "L_hyp positive term" in msg and "negative term" in msg
