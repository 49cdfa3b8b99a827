# Hyp2Former R50 on Cityscapes, H5 hierarchy (Table 7).
_BASE_: "Base-Cityscapes-Panoptic.yaml"
MODEL:
  HYP2FORMER:
    HYPERBOLIC_ON: True
    CURVATURE: 0.1
    HIERARCHY: "cityscapes_h5.yaml"
    EMBED_HEAD:
      DIM: 256
    MINING:
      MODE: "hierarchy"       # open-world inference; closed-world: --opts MODEL.HYP2FORMER.MINING.MODE closed
      LEVEL_SCORES: [2.0, 4.0, 2.0, 2.0]   # this project's choice for this depth (the paper gives H4's)
      DIV_WEIGHTS: [2.0, 3.0, 3.0, 3.0, 0.5]
    LOSS:
      WEIGHT: 0.5
      ALPHA_LEAF: 5.0
      ALPHA_ANC: 2.5
      DELTA: 0.5
      LEAF_ONLY: False
OUTPUT_DIR: "output/cityscapes/hyp2former_R50_h5"
