"""``python -m hyp2former.evaluate``: the file evaluator's command line from the training
environment; the command is :mod:`hyp2former_eval.cli` (``python -m hyp2former_eval`` runs it
without torch or detectron2)."""

from hyp2former_eval.cli import main

__all__ = ["main"]

if __name__ == "__main__":
    raise SystemExit(main())
