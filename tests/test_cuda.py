"""CUDA checks (``-m cuda``; skipped without a GPU; ``benchmarks/gpu_check.sh`` runs them)."""

from __future__ import annotations

import pytest
import torch

from conftest import tiny_cfg, two_segment_instances
from hyp2former.hyperbolic import lorentz as L

pytestmark = [pytest.mark.cuda,
              pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA GPU")]


def test_lorentz_on_cuda_equals_cpu_and_stays_fp32_under_fp16_autocast():
    torch.manual_seed(0)
    a, b = torch.randn(50, 16) * 3, torch.randn(40, 16) * 3
    ref = L.pairwise_dist(a, b, 0.1)
    with torch.autocast("cuda", dtype=torch.float16):
        got = L.pairwise_dist(a.cuda().half(), b.cuda().half(), 0.1)
    assert got.dtype == torch.float32
    torch.testing.assert_close(got.cpu(), L.pairwise_dist(a.half().float(), b.half().float(), 0.1),
                               rtol=1e-4, atol=1e-4)
    assert ref.shape == got.shape


def test_deformable_attention_cuda_matches_cpu():
    from hyp2former.modeling.pixel_decoder.ms_deform_attn import MSDeformAttn

    torch.manual_seed(0)
    m = MSDeformAttn(32, 2, 4, 2)
    shapes = torch.tensor([[8, 8], [4, 4]])
    q, ref = torch.randn(2, 10, 32), torch.rand(2, 10, 2, 2)
    v = torch.randn(2, 80, 32)
    cpu = m(q, ref, v, shapes)
    gpu = m.cuda()(q.cuda(), ref.cuda(), v.cuda(), shapes.cuda())
    torch.testing.assert_close(gpu.cpu(), cpu, rtol=1e-4, atol=1e-4)


@pytest.mark.parametrize("dtype", [torch.float16, torch.bfloat16])
def test_amp_training_step_on_cuda_is_finite(tiny_root, dtype):
    from detectron2.modeling import build_model

    torch.manual_seed(0)
    cfg = tiny_cfg(["MODEL.DEVICE", "cuda", "MODEL.HYP2FORMER.EMBED_HEAD.DIM", "8"],
                   base="configs/shapes_ow/hyp2former_mnv2.yaml")
    model = build_model(cfg).train()
    inst = two_segment_instances()
    batch = [{"image": torch.randint(0, 255, (3, 64, 64), dtype=torch.uint8), "instances": inst}]
    scaler = torch.amp.GradScaler("cuda", enabled=dtype == torch.float16)
    with torch.autocast("cuda", dtype=dtype):
        losses = model(batch)
    total = sum(losses.values())
    assert torch.isfinite(total) and all(v.dtype == torch.float32 for v in losses.values())
    scaler.scale(total).backward()
    assert all(torch.isfinite(p.grad).all() for p in model.parameters() if p.grad is not None)
