"""Multi-process training on CPU (gloo): 2 processes, and 2 "machines" on localhost."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from conftest import REPO, TINY_PREFIX
from hyp2former.engine.launch import free_local_url

WORKER = str(REPO / "tests" / "train_worker.py")
ITERS = "6"


def _start(root: Path, out: Path, *extra: str) -> subprocess.Popen:
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    return subprocess.Popen([sys.executable, "-W", "ignore", WORKER, str(root), str(out), ITERS, *extra],
                            cwd=REPO, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def _ok(p: subprocess.Popen) -> None:
    assert p.wait(timeout=600) == 0, p.stderr.read()[-3000:]


def _max_diff(a: dict, b: dict) -> float:
    return max((a[k].float() - b[k].float()).abs().max().item() for k in a if a[k].is_floating_point())


@pytest.fixture(scope="module")
def data(tiny_root) -> Path:
    from detectron2.data import DatasetCatalog

    DatasetCatalog.get(f"{TINY_PREFIX}_train")
    return tiny_root


def test_two_processes_train_in_step_and_rank0_checkpoints(data, tmp_path):
    out = tmp_path / "ddp"
    _ok(_start(data, out, "--processes", "2"))
    r0, r1 = torch.load(out / "rank0.pt"), torch.load(out / "rank1.pt")
    assert _max_diff(r0, r1) == 0.0  # DDP keeps the replicas identical
    assert (out / "model_final.pth").is_file() and (out / "last_checkpoint").is_file()
    # The 2-process checkpoint resumes in a 1-process run.
    (out / "last_checkpoint").write_text("model_0000004.pth")
    _ok(_start(data, out, "--resume"))
    assert torch.isfinite(torch.load(out / "rank0.pt")["sem_seg_head.predictor.class_embed.weight"]).all()


def test_two_machines_on_localhost(data, tmp_path):
    out = tmp_path / "machines"
    url = free_local_url()
    procs = [_start(data, out, "--machines", "2", "--machine-rank", str(r), "--dist-url", url) for r in (0, 1)]
    for p in procs:
        _ok(p)
    r0, r1 = torch.load(out / "rank0.pt"), torch.load(out / "rank1.pt")
    assert _max_diff(r0, r1) == 0.0 and (out / "model_final.pth").is_file()
