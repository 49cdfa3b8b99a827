# Hyp2Former R50 on Cityscapes, H4 hierarchy, c = 0.1 (the paper's main model, Tables 1, 2).
_BASE_: "Base-Cityscapes-Panoptic.yaml"
MODEL:
  HYP2FORMER:
    HYPERBOLIC_ON: True
    CURVATURE: 0.1
    HIERARCHY: "cityscapes_h4.yaml"
    EMBED_HEAD:
      DIM: 256
    MINING:
      MODE: "hierarchy"       # open-world inference; closed-world: --opts MODEL.HYP2FORMER.MINING.MODE closed
    LOSS:
      WEIGHT: 0.5
      ALPHA_LEAF: 5.0
      ALPHA_ANC: 2.5
      DELTA: 0.5
      LEAF_ONLY: False
OUTPUT_DIR: "output/cityscapes/hyp2former_R50_h4"
