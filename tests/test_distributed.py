"""Multi-process training on CPU (gloo): 2 processes, and 2 "machines" on localhost, train as one
process on the union of their batches; SyncBN's statistics span the processes."""

from __future__ import annotations

import copy
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from conftest import REPO, TINY_PREFIX
from hyp2former.engine.launch import free_local_url, launch

WORKER = str(REPO / "tests" / "train_worker.py")
ITERS = "4"
# The Hyp2Former recipe (weighted CE, point-sampled mask losses, L_hyp's batch-wide terms),
# 4 images per step: 1 process × 4 images, or 2 × 2.
RECIPE = ["--record", "--base", "configs/shapes_ow/hyp2former_mnv2.yaml", "SOLVER.IMS_PER_BATCH", "4",
          "MODEL.MOBILENET_V2.NORM", "FrozenBN"]


def _start(root: Path, out: Path, *extra: str, iters: str = ITERS) -> subprocess.Popen:
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    return subprocess.Popen([sys.executable, "-W", "ignore", WORKER, str(root), str(out), iters, *extra],
                            cwd=REPO, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def _ok(p: subprocess.Popen) -> None:
    assert p.wait(timeout=600) == 0, p.stderr.read()[-3000:]


def _max_diff(a: dict, b: dict, skip: frozenset = frozenset()) -> float:
    return max((a[k].float() - b[k].float()).abs().max().item()
               for k in a if a[k].is_floating_point() and k not in skip)


# The 1×1 input projections' biases feed GroupNorm with one channel per group in the tiny model
# (32 groups, 32 channels), which removes any per-channel constant, so their true gradient is
# exactly 0 and what they get is float noise; AdamW divides that noise by
# its own running size and moves them by up to ±lr whatever the noise is. Not compared (their
# gradients are checked to be noise-sized instead).
GAUGE_PARAMS = frozenset(f"sem_seg_head.pixel_decoder.input_proj.{i}.0.bias" for i in range(3))


def _assert_same_steps(one: list[dict], other: list[dict]) -> None:
    assert [s["iter"] for s in one] == [s["iter"] for s in other] == list(range(int(ITERS)))
    assert "loss_hyp" in one[0]["losses"] and "loss_ce" in one[0]["losses"]
    skip = GAUGE_PARAMS
    for a, b in zip(one, other):
        top = max(g.abs().max().item() for g in a["grads"].values())
        assert all(a["grads"][k].abs().max().item() < 1e-4 * top for k in skip)
        assert set(a["losses"]) == set(b["losses"])
        for k, v in a["losses"].items():  # rank-averaged losses = the one-process losses
            assert abs(v - b["losses"][k]) <= 1e-6 * max(1.0, abs(v)), (a["iter"], k, v, b["losses"][k])
        # float32 round-off only: gradients to 1e-3 of their largest entry, weights to 1 % of a
        # learning-rate step (lr 1e-3)
        assert _max_diff(a["grads"], b["grads"], skip) < 1e-3 * top, a["iter"]
        assert _max_diff(a["weights"], b["weights"], skip) < 1e-5, a["iter"]
    # The weights move (the comparison is not between two untouched models).
    assert _max_diff(one[0]["weights"], one[-1]["weights"], skip) > 1e-2


@pytest.fixture(scope="module")
def data(tiny_root) -> Path:
    from detectron2.data import DatasetCatalog

    DatasetCatalog.get(f"{TINY_PREFIX}_train")
    return tiny_root


@pytest.fixture(scope="module")
def one_process(data, tmp_path_factory) -> list[dict]:
    out = tmp_path_factory.mktemp("one")
    _ok(_start(data, out, *RECIPE))
    return torch.load(out / "steps.pt")


def test_two_processes_train_as_one_on_the_union_batch(data, one_process, tmp_path):
    out = tmp_path / "ddp"
    _ok(_start(data, out, *RECIPE, "--processes", "2"))
    r0, r1 = torch.load(out / "rank0.pt"), torch.load(out / "rank1.pt")
    assert _max_diff(r0, r1) == 0.0  # DDP keeps the replicas identical
    _assert_same_steps(one_process, torch.load(out / "steps.pt"))
    assert (out / "model_final.pth").is_file() and (out / "last_checkpoint").is_file()
    # The 2-process checkpoint resumes in a 1-process run, from the next iteration on.
    _ok(_start(data, out, *RECIPE, "--resume", iters="6"))
    assert [s["iter"] for s in torch.load(out / "steps.pt")] == [4, 5]
    assert torch.isfinite(torch.load(out / "rank0.pt")["sem_seg_head.predictor.class_embed.weight"]).all()


def test_two_machines_on_localhost_train_as_one(data, one_process, tmp_path):
    out = tmp_path / "machines"
    url = free_local_url()
    procs = [_start(data, out, *RECIPE, "--machines", "2", "--machine-rank", str(r), "--dist-url", url)
             for r in (0, 1)]
    for p in procs:
        _ok(p)
    r0, r1 = torch.load(out / "rank0.pt"), torch.load(out / "rank1.pt")
    assert _max_diff(r0, r1) == 0.0 and (out / "model_final.pth").is_file()
    _assert_same_steps(one_process, torch.load(out / "steps.pt"))


@pytest.mark.parametrize("config", ["mask2former_mnv2", "hyp2former_mnv2_leaf_only", "hyp2former_mnv2_c0"])
def test_every_recipe_trains_in_two_processes(data, config, tmp_path):
    """No unused-parameter error (DDP raises at the second step) in the other recipes."""
    out = tmp_path / config
    _ok(_start(data, out, "--base", f"configs/shapes_ow/{config}.yaml", "--processes", "2", iters="2"))
    assert _max_diff(torch.load(out / "rank0.pt"), torch.load(out / "rank1.pt")) == 0.0


# ---------------------------------------------------------------- SyncBN over gloo
def _sync_bn_grads(out: str, images: int) -> None:
    """Rank r: the backbone's float64 outputs and rank-averaged gradients on its share of 4 images."""
    import torch.distributed as dist

    from hyp2former.modeling.backbone.mobilenet_v2 import MobileNetV2Backbone

    torch.manual_seed(0)
    net = MobileNetV2Backbone(["res2", "res3", "res4", "res5"], "SyncBN", 1, "").train().double()
    g = torch.Generator().manual_seed(1)
    x = torch.randn(4, 3, 64, 64, generator=g, dtype=torch.float64)
    probes = {k: torch.randn(v.channels, 64 // v.stride, 64 // v.stride, generator=g, dtype=torch.float64)
              for k, v in net.output_shape().items()}
    w = dist.get_world_size() if dist.is_initialized() else 1
    rank = dist.get_rank() if dist.is_initialized() else 0
    share = x[rank * images: (rank + 1) * images]
    feats = net(share)
    (sum((feats[k] * probes[k]).sum() for k in probes) * w / 4).backward()  # W × this rank's share of the mean
    grads = {k: p.grad.clone() for k, p in net.named_parameters() if p.grad is not None}
    if w > 1:
        for v in grads.values():
            dist.all_reduce(v)
            v /= w
    torch.save({"grads": grads, "feats": {k: v.detach() for k, v in feats.items()},
                "running_var": {k: b.clone() for k, b in net.named_buffers() if k.endswith("running_var")}},
               f"{out}/rank{rank}.pt")


def test_sync_batchnorm_over_two_cpu_processes_equals_one_process(tmp_path):
    """In float64 (no float32 round-off, which a random-init MobileNetV2 amplifies backwards):
    2 gloo processes × 2 images give the outputs, gradients and running statistics of 1 × 4."""
    one, two = tmp_path / "one", tmp_path / "two"
    one.mkdir(), two.mkdir()
    _sync_bn_grads(str(one), 4)
    launch(_sync_bn_grads, 2, args=(str(two), 2))
    ref, r0, r1 = (torch.load(p) for p in (one / "rank0.pt", two / "rank0.pt", two / "rank1.pt"))
    for k, v in ref["feats"].items():
        got = torch.cat([r0["feats"][k], r1["feats"][k]])
        assert (got - v).abs().max() <= 1e-9 * v.abs().max(), k
    top = max(v.abs().max() for v in ref["grads"].values())
    for k, v in ref["grads"].items():
        assert (r0["grads"][k] - v).abs().max() <= 1e-10 * top, k
    assert _max_diff(ref["running_var"], r0["running_var"]) < 1e-9
    # Control: statistics of rank 0's 2 images alone (what per-process BN computes) differ.
    alone = tmp_path / "alone"
    alone.mkdir()
    _sync_bn_grads(str(alone), 2)
    assert (torch.load(alone / "rank0.pt")["feats"]["res5"] - ref["feats"]["res5"][:2]).abs().max() > 1e-3


def test_sync_batchnorm_in_one_process_is_batchnorm():
    from hyp2former.modeling.sync_batchnorm import SyncBatchNorm2d, convert_sync_batchnorm

    torch.manual_seed(0)
    bn = torch.nn.Sequential(torch.nn.Conv2d(3, 4, 3), torch.nn.BatchNorm2d(4))
    sync = convert_sync_batchnorm(copy.deepcopy(bn))
    assert isinstance(sync[1], SyncBatchNorm2d)
    x = torch.randn(2, 3, 8, 8)
    assert torch.equal(bn(x), sync(x))
    assert torch.equal(bn[1].running_var, sync[1].running_var)
    bn.eval(), sync.eval()
    assert torch.equal(bn(x), sync(x))
