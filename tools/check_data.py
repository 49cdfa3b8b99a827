#!/usr/bin/env python
"""Check an installed dataset before a long run: every image, PNG and segment of every named dataset.

The options: ``--help``; the code: :mod:`hyp2former.data.tools.check_cli`.
"""

from __future__ import annotations

import hyp2former_eval.early_help  # noqa: F401  (next: --help answered without loading torch)

import hyp2former.quiet  # noqa: F401  (before detectron2: fvcore's import-time notices)

from hyp2former.data.tools.check_cli import main

if __name__ == "__main__":
    raise SystemExit(main())
