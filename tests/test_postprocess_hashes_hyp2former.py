"""The recorded post-processing answers of the Hyp2Former zoo model: every mining mode, both K
scopes and both extensions (``tests/test_postprocess_hashes.py`` checks the baseline's)."""

from __future__ import annotations

import postprocess_hashes as ph


def test_hyp2formers_modes_scopes_and_extensions_give_the_recorded_outputs():
    ph.check_recorded("hyp2former/")
