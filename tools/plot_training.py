#!/usr/bin/env python
"""Loss and PQ curves of a training run, from its ``metrics.json``.

The options: ``--help``; the code: :mod:`hyp2former.engine.plot_training_cli`.
"""

from __future__ import annotations

import hyp2former_eval.early_help  # noqa: F401  (next: --help answered without loading torch)

from hyp2former.engine.plot_training_cli import main

if __name__ == "__main__":
    raise SystemExit(main())
