# Mask2Former baseline (hyperbolic parts off) on Cityscapes, same recipe.
_BASE_: "Base-Cityscapes-Panoptic.yaml"
OUTPUT_DIR: "output/cityscapes/mask2former_R50"
