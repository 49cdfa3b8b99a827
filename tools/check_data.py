#!/usr/bin/env python
"""Check an installed dataset before a long run: every image, PNG and segment of every named dataset.

The options: ``--help``; the code: :mod:`hyp2former_data.check_cli` (no torch).
"""

from __future__ import annotations

from hyp2former_data.check_cli import main

if __name__ == "__main__":
    raise SystemExit(main())
