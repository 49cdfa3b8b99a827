"""``python -m hyp2former_eval``: the file evaluator's command line (:mod:`.cli`)."""

from .cli import main

if __name__ == "__main__":
    raise SystemExit(main())
