"""``python -m hyp2former_runtime``: the runtime's command line (:mod:`.predict_cli`), under the
tools' thread policy: OpenMP threads sleep while they wait (``OMP_WAIT_POLICY=PASSIVE`` unless
set), set before the engine (ONNX Runtime, or torch for a TorchScript export) loads; measured in
docs/BENCHMARKS.md, "Threads on a shared CPU"."""

from hyp2former_eval.command import thread_policy

thread_policy()

from .predict_cli import main  # noqa: E402  (after the policy: predict_cli's engine reads it when it loads)

__all__ = ["main"]

if __name__ == "__main__":
    raise SystemExit(main())
