"""Names the experiment commands share, with no model code (their ``--help`` reads them before
anything heavy loads): the shapes_ow splits, the zoo models the demo compares, the tuning grids."""

from __future__ import annotations

__all__ = ["ANOMALY_MAP", "ANOMALY_MAP_RECORD", "ANOMALY_MAP_RULE", "ANOMALY_MAP_RULE_KEY", "BASELINE", "CLOSED",
           "EXTENSIONS", "HYP2FORMER", "OPEN", "REPORT_SPLITS", "THRESHOLD_GRID", "TOP_K_GRID", "TUNING_SPLIT"]

BASELINE = "shapes_ow/mask2former_mnv2"
HYP2FORMER = "shapes_ow/hyp2former_mnv2"
CLOSED, OPEN = "shapes_ow_val_closed", "shapes_ow_val_open"
REPORT_SPLITS = (OPEN, CLOSED)
TUNING_SPLIT = "shapes_ow_val_open_tune"
# Short CPU schedules leave the classifier under-confident, so Mask2Former's 0.8 drops most
# thing queries; the grid runs from it down.
THRESHOLD_GRID = (0.8, 0.7, 0.6, 0.5, 0.4, 0.3)
TOP_K_GRID = (1, 2, 3, 4, 6)
EXTENSIONS = ("mask_quality", "known_rejection")

# The dense anomaly map the demo and the road-anomaly views use (MODEL.HYP2FORMER.MINING.ANOMALY_MAP),
# chosen for HYP2FORMER on TUNING_SPLIT by `python tools/compare_anomaly_maps.py --choose`, which
# records every map it tried in ANOMALY_MAP_RECORD (tests/test_anomaly_maps.py checks the two agree).
ANOMALY_MAP = "hierarchy"
ANOMALY_MAP_RECORD = "docs/anomaly_maps/choice.json"  # from the checkout's root
ANOMALY_MAP_RULE_KEY = "pixel/AUPRC"
ANOMALY_MAP_RULE = "the highest pixel AUPRC (SegmentMeIfYouCan's main pixel metric) on the tuning split; ties: the " \
                   "earlier map"
