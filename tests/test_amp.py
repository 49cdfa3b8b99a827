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


@pytest.mark.parametrize("base", ["configs/shapes_ow/mask2former_mnv2.yaml", "configs/shapes_ow/hyp2former_mnv2.yaml"])
def test_bfloat16_inference_route_runs_the_network_in_bf16_and_returns_float32(tiny_root, base):
    """``MODEL.PRECISION bfloat16``: the network under autocast, its outputs float32 and close to
    float32's; float32 (the default) is the model as it was (the same outputs, bit for bit)."""
    from detectron2.modeling import build_model

    torch.manual_seed(0)
    fp32 = build_model(tiny_cfg(["MODEL.HYP2FORMER.EMBED_HEAD.DIM", "8"], base=base)).eval()
    bf16 = build_model(tiny_cfg(["MODEL.HYP2FORMER.EMBED_HEAD.DIM", "8", "MODEL.PRECISION", "bfloat16"],
                                base=base)).eval()
    bf16.load_state_dict(fp32.state_dict())
    assert fp32.precision == "float32" and bf16.precision == "bfloat16"
    images = fp32.preprocess(_batch())
    seen = []
    conv = next(m for m in bf16.backbone.modules() if isinstance(m, torch.nn.Conv2d))
    hook = conv.register_forward_hook(lambda m, i, o: seen.append(o.dtype))
    with torch.inference_mode():
        a, b = fp32.network_outputs(images), bf16.network_outputs(images)
        again = fp32.network_outputs(images)
    hook.remove()
    assert seen == [torch.bfloat16]  # the backbone ran in bfloat16
    for key in ("pred_logits", "pred_masks") + (("hyp_embed",) if "hyp_embed" in a else ()):
        assert b[key].dtype == torch.float32, key
        assert torch.equal(a[key], again[key]), key
        err = (a[key] - b[key]).abs().max().item()
        assert 0 < err <= 0.1 * a[key].abs().max().item() + 0.05, (key, err)
    with pytest.raises(ValueError, match="precision 'float16'"):
        type(fp32)(**{**{k: getattr(fp32, k) for k in ("backbone", "sem_seg_head", "criterion", "postprocess",
                                                        "num_queries", "size_divisibility")},
                      "pixel_mean": (0.0, 0.0, 0.0), "pixel_std": (1.0, 1.0, 1.0), "precision": "float16"})
