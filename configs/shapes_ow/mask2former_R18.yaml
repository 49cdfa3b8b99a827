# Mask2Former baseline on shapes_ow with a from-scratch ResNet-18 (no ImageNet weights
# are installable here); much slower to converge on CPU than the MobileNetV2 config.
_BASE_: "Base-shapes_ow.yaml"
MODEL:
  BACKBONE:
    NAME: "build_resnet_backbone"
    FREEZE_AT: 0
  RESNETS:
    DEPTH: 18
    RES2_OUT_CHANNELS: 64
    STRIDE_IN_1X1: False
    NORM: "BN"
    OUT_FEATURES: ["res2", "res3", "res4", "res5"]
  PIXEL_MEAN: [123.675, 116.280, 103.530]
  PIXEL_STD: [58.395, 57.120, 57.375]
SOLVER:
  MAX_ITER: 20000
OUTPUT_DIR: "output/shapes_ow/mask2former_R18"
