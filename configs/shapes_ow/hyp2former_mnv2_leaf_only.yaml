# Hyp2Former on shapes_ow, Table 6 ablation: L_leaf without L_ancestor.
# Everything else is hyp2former_mnv2.yaml (same recipe, iterations and schedule).
_BASE_: "hyp2former_mnv2.yaml"
MODEL:
  HYP2FORMER:
    LOSS:
      LEAF_ONLY: True
OUTPUT_DIR: "output/shapes_ow/hyp2former_mnv2_leaf_only"
