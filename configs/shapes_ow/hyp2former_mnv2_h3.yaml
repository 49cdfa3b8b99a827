# Hyp2Former on shapes_ow, Table 7 ablation: the coarser hierarchy H3 (no families / stuff groups).
# Everything else is hyp2former_mnv2.yaml (same recipe, iterations and schedule).
_BASE_: "hyp2former_mnv2.yaml"
MODEL:
  HYP2FORMER:
    HIERARCHY: "shapes_ow_h3.yaml"
    MINING:
      LEVEL_SCORES: [2.0, 2.0]   # levels 0, 1 (this project's choice; the paper gives H4's)
      DIV_WEIGHTS: [2.0, 3.0, 3.0]  # object subtree, levels 0, 1
OUTPUT_DIR: "output/shapes_ow/hyp2former_mnv2_h3"
