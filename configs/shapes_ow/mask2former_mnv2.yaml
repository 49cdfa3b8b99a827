# Mask2Former baseline (hyperbolic parts off) on shapes_ow: ImageNet MobileNetV2 backbone.
# The model zoo's `shapes_ow/mask2former_mnv2` checkpoint was trained with this file.
_BASE_: "Base-shapes_ow.yaml"
MODEL:
  BACKBONE:
    NAME: "build_mobilenet_v2_backbone"
  MOBILENET_V2:
    PRETRAINED: "fdet-offline"
    NORM: "FrozenBN"
    FREEZE_AT: 1
SOLVER:
  MAX_ITER: 5000
TEST:
  EVAL_PERIOD: 1000
OUTPUT_DIR: "output/shapes_ow/mask2former_mnv2"
