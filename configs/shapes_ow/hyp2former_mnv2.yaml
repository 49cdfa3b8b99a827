# Hyp2Former on shapes_ow: exactly the baseline recipe (mask2former_mnv2.yaml: same
# iterations, seed, schedule) plus the hyperbolic branch and L_hyp (paper loss settings).
_BASE_: "mask2former_mnv2.yaml"
MODEL:
  HYP2FORMER:
    HYPERBOLIC_ON: True
    CURVATURE: 0.1
    HIERARCHY: ""            # from the dataset metadata: shapes_ow.yaml (H4)
    EMBED_HEAD:
      DIM: 128               # = HIDDEN_DIM of the shapes recipe
      PROJECTION: "linear"
    LOSS:
      WEIGHT: 0.5
      ALPHA_LEAF: 5.0
      ALPHA_ANC: 2.5
      DELTA: 0.5
    PARAM_GROUP:
      LR_MULTIPLIER: 100.0
OUTPUT_DIR: "output/shapes_ow/hyp2former_mnv2"
