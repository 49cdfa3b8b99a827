#!/usr/bin/env python
"""A static results page comparing two runs image by image (NumPy and OpenCV; detectron2's
Visualizer where installed).

The options: ``--help``; the code: :mod:`hyp2former_eval.page.cli`.
"""

from __future__ import annotations

import thread_policy  # noqa: F401  (first: the OpenMP wait policy)

from hyp2former_eval.page.cli import main

if __name__ == "__main__":
    raise SystemExit(main())
