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
# Frame counts are those of the full release, asserted when a split is complete
# (test: 1,203 label files; train: 1,036).
all_obstacles:
  description: "every obstacle (labelIds >= 2) is unknown; all labelled frames (SegmentMeIfYouCan's LostAndFound-testValid)"
  void_label_ids: []
  exclude_locations: []
  frames: {test: 1186, train: 1030}
no_known:
  description: "known-class obstacles (bicycle, kid dummy, kids) and non-hazards are VOID; every other obstacle is unknown; all labelled frames"
  void_label_ids: [23, 26, 31, 33, 34, 36, 37, 38, 39, 40, 41, 42, 43]
  exclude_locations: []
  frames: {test: 1186, train: 1030}
smiyc_no_known:
  description: "SegmentMeIfYouCan's LostAndFound-testNoKnown: the children's location 15_Rechbergstr_Deckenpfronn left out; every other obstacle is unknown"
  void_label_ids: []
  exclude_locations: [15_Rechbergstr_Deckenpfronn]
  frames: {test: 1043}
