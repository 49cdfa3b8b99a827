"""``python -m hyp2former_runtime``: the runtime's command line (:mod:`.predict_cli`)."""

from .predict_cli import main

__all__ = ["main"]

if __name__ == "__main__":
    raise SystemExit(main())
