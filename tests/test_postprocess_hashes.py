"""The post-processing pipeline gives exactly the answers recorded for it: both zoo models on
every image of shapes_ow val_closed and val_open (and 512 x 1024 mosaics, where the cap and the
competition take their low-resolution and banded routes), for every mining mode, both K scopes
and both extensions (``tests/postprocess_hashes.py`` records and recomputes them)."""

from __future__ import annotations

import json

import postprocess_hashes as ph
import pytest


def test_every_mode_scope_and_extension_gives_the_recorded_outputs():
    stored = json.loads(ph.STORE.read_text())
    if stored["platform"] != ph.platform_key():
        pytest.skip(f"hashes recorded on {stored['platform']}, this machine is {ph.platform_key()}: float results "
                    "of the network differ between CPU kernels (tests/postprocess_hashes.py --write records them)")
    assert set(stored["hashes"]) == set(ph.CASES)
    got = ph.compute(log=lambda *_: None)
    wrong = {(case, split) for case, splits in stored["hashes"].items() for split, h in splits.items()
             if got[case].get(split) != h}
    assert not wrong, sorted(wrong)
