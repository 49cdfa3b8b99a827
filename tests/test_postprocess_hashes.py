"""The post-processing pipeline gives exactly the answers recorded for it: both zoo models on
every image of shapes_ow val_closed and val_open (and 512 x 1024 mosaics, where the cap and the
competition take their low-resolution and banded routes), for every mining mode, both K scopes
and both extensions (``tests/postprocess_hashes.py`` records and recomputes them). The baseline's
cases here, Hyp2Former's in ``test_postprocess_hashes_hyp2former.py`` (two files: the suite runs
files on both cores)."""

from __future__ import annotations

import postprocess_hashes as ph


def test_the_baselines_modes_and_extensions_give_the_recorded_outputs():
    ph.check_recorded("baseline/")
