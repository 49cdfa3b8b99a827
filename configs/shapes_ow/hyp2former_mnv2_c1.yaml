# Hyp2Former on shapes_ow, Curvature ablation: c = 1.
# Everything else is hyp2former_mnv2.yaml (same recipe, iterations and schedule).
_BASE_: "hyp2former_mnv2.yaml"
MODEL:
  HYP2FORMER:
    CURVATURE: 1.0
OUTPUT_DIR: "output/shapes_ow/hyp2former_mnv2_c1"
