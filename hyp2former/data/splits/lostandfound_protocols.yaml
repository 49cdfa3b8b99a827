# Lost&Found evaluation protocols: which obstacles of `gtCoarse` labelIds (>= 2) become `unknown`
# segments, which are VOID, and which frames are kept. `datasets/prepare_lostandfound.py --protocol`
# picks one or more; each writes its own JSON and PNG folder, registered as
# `lostandfound_<split>_panoptic_<protocol>`, and every evaluation of it prints the protocol's name.
#
# Label ids follow the Lost&Found label table as read by meta-ood (robin-chan/meta-ood,
# src/dataset/lostandfound.py): 0 unlabelled / out of ROI, 1 free space (road), 2-43 obstacles.
# Obstacles of known Cityscapes classes: 23 bicycle, 26 kid dummy, 40-43 kids (a Cityscapes model
# rightly calls them `bicycle` / `person`). "Random non-hazards", which meta-ood ignores: ids 31, 33,
# 34 and 36-39 (its names: lying marker pole, lying post, post stand, timber, wheel cap, thin wood).
# `exclude_prefixes`: frames whose name (`<location>_<sequence>_<frame>`) starts with one are left
# out (a location's name leaves out the whole location). Frames whose labels are all 0 are left out
# by every protocol (17 of the test split). Frame counts are those of the full release, asserted
# when a split is complete (test: 1,203 label files; train: 1,036).
all_obstacles:
  description: "every obstacle (labelIds >= 2) is unknown; all labelled frames (SegmentMeIfYouCan's LostAndFound-testValid)"
  void_label_ids: []
  exclude_prefixes: []
  frames: {test: 1186, train: 1030}
no_known:
  description: "known-class obstacles (bicycle, kid dummy, kids) and non-hazards are VOID; every other obstacle is unknown; all labelled frames"
  void_label_ids: [23, 26, 31, 33, 34, 36, 37, 38, 39, 40, 41, 42, 43]
  exclude_prefixes: []
  frames: {test: 1186, train: 1030}
smiyc_no_known:
  description: "SegmentMeIfYouCan's LostAndFound-testNoKnown: the frames of its list (the children's location and three bicycle sequences left out); every other obstacle is unknown"
  void_label_ids: []
  # road_anomaly_benchmark/datasets/tracks.py, LostAndFound-testNoKnown: `exclude_prefix` (children,
  # then bicycles) beside the 17 invalid frames, expected_length 1043
  exclude_prefixes: [15_Rechbergstr_Deckenpfronn, 01_Hanns_Klemm_Str_45_000006, 01_Hanns_Klemm_Str_45_000007,
                     10_Schlossberg_9_000004]
  frames: {test: 1043}
