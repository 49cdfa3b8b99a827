# Mask2Former baseline (hyperbolic parts off) on shapes_ow: ImageNet MobileNetV2 backbone.
# The 5,000-iteration schedule of the paper tables; the model zoo's `shapes_ow/mask2former_mnv2`
# checkpoint is this recipe on the long schedule of mask2former_mnv2_long.yaml.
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
