"""Exact resume: a run SIGKILLed at a random iteration and resumed ends with the weights of the
uninterrupted run; broken checkpoints are clear errors; checkpoints load with weights_only."""

from __future__ import annotations

import os
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from conftest import REPO, TINY_PREFIX
from hyp2former.engine import CheckpointError, build_train_stream_loader

WORKER = str(REPO / "tests" / "train_worker.py")
ITERS = "16"


def _run(root: Path, out: Path, *extra: str, timeout: int = 600) -> subprocess.Popen:
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    return subprocess.Popen([sys.executable, "-W", "ignore", WORKER, str(root), str(out), ITERS, *extra],
                            cwd=REPO, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def _final(out: Path) -> dict:
    return torch.load(out / "model_final.pth", map_location="cpu")["model"]  # weights_only default


@pytest.fixture(scope="module")
def reference_run(tiny_root, tmp_path_factory) -> Path:
    """An uninterrupted run (shared by the tests of this module)."""
    from detectron2.data import DatasetCatalog

    DatasetCatalog.get(f"{TINY_PREFIX}_train")  # the tiny copy exists before the workers start
    out = tmp_path_factory.mktemp("reference")
    p = _run(tiny_root, out)
    assert p.wait(timeout=600) == 0, p.stderr.read()
    return out


def test_sigkilled_run_resumes_to_the_uninterrupted_weights(tiny_root, reference_run, tmp_path):
    ref_dir, cut_dir = reference_run, tmp_path / "cut"
    rng = random.Random()
    # Kill at a random moment after the first checkpoint (iteration 5) and before the end; a
    # kill that lands after the run wrote model_final.pth (it may still be exiting) tests
    # nothing, so it is retried with a shorter delay.
    for attempt in range(4):
        shutil.rmtree(cut_dir, ignore_errors=True)
        cut = _run(tiny_root, cut_dir)
        deadline = time.time() + 300
        while not (cut_dir / "model_0000004.pth").is_file():
            assert cut.poll() is None and time.time() < deadline, "the run ended before its first checkpoint"
            time.sleep(0.05)
        time.sleep(rng.uniform(0.0, 1.5) / 2**attempt)
        cut.send_signal(signal.SIGKILL)
        cut.wait(timeout=60)
        if not (cut_dir / "model_final.pth").is_file():
            break
    else:
        pytest.fail("every kill came after the run had finished")
    # A kill between a checkpoint file appearing and detectron2 tagging it in last_checkpoint
    # leaves no tag (first checkpoint) or the previous one: the resume must still match.
    tag = cut_dir / "last_checkpoint"
    print(f"killed after checkpoint {tag.read_text().strip() if tag.is_file() else 'none tagged'} "
          f"(attempt {attempt + 1})")
    res = _run(tiny_root, cut_dir, "--resume")
    assert res.wait(timeout=600) == 0, res.stderr.read()
    a, b = _final(ref_dir), _final(cut_dir)
    assert a.keys() == b.keys()
    diff = max((a[k].float() - b[k].float()).abs().max().item() for k in a if a[k].is_floating_point())
    assert diff == 0.0, f"max |Δw| = {diff}"


def test_broken_last_checkpoint_is_a_clear_error(tiny_root, reference_run, tmp_path):
    import shutil

    out = tmp_path / "run"
    shutil.copytree(reference_run, out)
    (out / "last_checkpoint").write_text("model_final.pth")
    final = out / "model_final.pth"
    data = final.read_bytes()
    final.write_bytes(data[: len(data) // 3])  # truncated
    p = _run(tiny_root, out, "--resume")
    assert p.wait(timeout=600) != 0
    err = p.stderr.read()
    assert "CheckpointError" in err and str(final) in err
    (out / "last_checkpoint").write_text("model_9999999.pth")  # names a missing file
    p = _run(tiny_root, out, "--resume")
    assert p.wait(timeout=600) != 0
    err = p.stderr.read()
    assert "CheckpointError" in err and "model_9999999.pth" in err and "does not exist" in err


def test_stream_is_the_same_for_any_workers_resume_point_and_ranks():
    import numpy as np

    dicts = [{"i": i} for i in range(7)]

    def mapper(d):
        return {"i": d["i"], "r": float(np.random.rand()), "t": float(torch.rand(()))}

    def take(n, **kw):
        it = iter(build_train_stream_loader(dicts, mapper, 11, 4, kw.pop("workers", 0), **kw))
        return [next(it) for _ in range(n)]

    full = take(8)
    assert take(8, workers=2) == full
    assert take(3, start_batch=5) == full[5:]
    r0, r1 = take(8, rank=0, world_size=2), take(8, rank=1, world_size=2)
    assert [a + b for a, b in zip(r0, r1)] == full
    assert sorted(x["i"] for b in full[:7] for x in b) == sorted(list(range(7)) * 4)  # epochs cover the data
    with pytest.raises(ValueError, match="divisible"):
        build_train_stream_loader(dicts, mapper, 0, 5, 0, world_size=2)


def test_checkpoint_error_type_is_exported():
    assert issubclass(CheckpointError, RuntimeError)
