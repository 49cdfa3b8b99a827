# Hyp2Former R50 on open-world COCO (paper Table 3): c = 0.1, H4 COCO hierarchy, paper loss.
_BASE_: "Base-COCO-Panoptic-OW.yaml"
MODEL:
  HYP2FORMER:
    HYPERBOLIC_ON: True
    CURVATURE: 0.1
    HIERARCHY: "coco_openworld_h4.yaml"
    EMBED_HEAD:
      DIM: 256
    MINING:
      MODE: "hierarchy"       # open-world inference; closed-world: --opts MODEL.HYP2FORMER.MINING.MODE closed
    LOSS:
      WEIGHT: 0.5
      ALPHA_LEAF: 5.0
      ALPHA_ANC: 2.5
      DELTA: 0.5
OUTPUT_DIR: "output/coco/hyp2former_R50_ow"
