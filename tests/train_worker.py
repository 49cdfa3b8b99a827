"""A tiny training run in its own process, for the fault tests (``tests/test_resume.py``).

    python tests/train_worker.py DATA_ROOT OUTPUT_DIR MAX_ITER [--resume] [--base CONFIG]
        [--record] [--processes N] [--machines M --machine-rank R --dist-url URL] [OPTS...]

Trains the tiny test model (conftest's ``tiny_cfg`` over ``CONFIG``, default the baseline) on
the tiny ``shapes_ow`` copy under ``DATA_ROOT`` with a checkpoint every 5 iterations, in ``N``
processes per machine through ``hyp2former.engine.launch``; every rank writes ``rank<r>.pt``
(its final weights) beside the checkpoints. ``--record``: rank 0 also writes ``steps.pt``, the
rank-averaged losses, the gradients and the weights after every iteration. Not collected by pytest.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from detectron2.engine import HookBase  # noqa: E402

from conftest import TINY_PREFIX, TINY_SPEC, tiny_cfg  # noqa: E402
from hyp2former.data import register_shapes_ow  # noqa: E402
from hyp2former.engine import Trainer  # noqa: E402


def _flag(argv: list[str], name: str, default: str) -> tuple[str, list[str]]:
    if name in argv:
        i = argv.index(name)
        return argv[i + 1], argv[:i] + argv[i + 2:]
    return default, argv


class _Recorder(HookBase):
    """Rank 0: the rank-averaged losses (detectron2's metrics) and the weights after each step."""

    def __init__(self, path: Path) -> None:
        self.path, self.steps = path, []

    def after_step(self) -> None:
        import torch
        from detectron2.utils import comm

        if not comm.is_main_process():
            return
        losses = {k: v for k, (v, _) in self.trainer.storage.latest().items() if k.startswith(("loss", "total_loss"))}
        model = self.trainer.model.module if hasattr(self.trainer.model, "module") else self.trainer.model
        weights = {k: p.detach().clone() for k, p in model.named_parameters()}
        grads = {k: p.grad.detach().clone() for k, p in model.named_parameters() if p.grad is not None}
        self.steps.append({"iter": self.trainer.iter, "losses": losses, "weights": weights, "grads": grads})
        torch.save(self.steps, self.path)


def train(root: str, out: str, max_iter: str, resume: bool, base: str, record: bool, opts: list[str]) -> None:
    import torch
    from detectron2.utils import comm

    register_shapes_ow(TINY_PREFIX, root=root, spec=TINY_SPEC)
    cfg = tiny_cfg(["OUTPUT_DIR", out, "SOLVER.MAX_ITER", max_iter, "SOLVER.CHECKPOINT_PERIOD", "5",
                    "TEST.EVAL_PERIOD", "0", "SOLVER.BASE_LR", "0.001", "SEED", "3", *opts], base=base)
    cfg.freeze()
    trainer = Trainer(cfg)
    if record:
        trainer.register_hooks([_Recorder(Path(out) / "steps.pt")])
    trainer.resume_or_load(resume=resume)
    trainer.train()
    model = trainer.model.module if hasattr(trainer.model, "module") else trainer.model
    # Parameters only: BN running statistics stay per process on CPU (no SyncBN over gloo).
    torch.save({k: v.detach().clone() for k, v in model.named_parameters()}, Path(out) / f"rank{comm.get_rank()}.pt")


def main(argv: list[str]) -> int:
    from hyp2former.engine.launch import launch

    root, out, max_iter = argv[0], argv[1], argv[2]
    rest = argv[3:]
    resume, record = "--resume" in rest, "--record" in rest
    rest = [a for a in rest if a not in ("--resume", "--record")]
    base, rest = _flag(rest, "--base", "configs/shapes_ow/mask2former_mnv2.yaml")
    procs, rest = _flag(rest, "--processes", "1")
    machines, rest = _flag(rest, "--machines", "1")
    machine_rank, rest = _flag(rest, "--machine-rank", "0")
    url, rest = _flag(rest, "--dist-url", "auto")
    launch(train, int(procs), int(machines), int(machine_rank), url,
           args=(root, out, max_iter, resume, base, record, rest))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
