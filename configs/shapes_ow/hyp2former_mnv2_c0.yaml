# Hyp2Former on shapes_ow, Curvature ablation: c = 0, the Euclidean limit (the paper's `R, c=0` row).
# Everything else is hyp2former_mnv2.yaml (same recipe, iterations and schedule).
_BASE_: "hyp2former_mnv2.yaml"
MODEL:
  HYP2FORMER:
    CURVATURE: 0.0
OUTPUT_DIR: "output/shapes_ow/hyp2former_mnv2_c0"
