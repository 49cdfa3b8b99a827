# Mask2Former baseline (hyperbolic parts off) on open-world COCO, same recipe.
_BASE_: "Base-COCO-Panoptic-OW.yaml"
OUTPUT_DIR: "output/coco/mask2former_R50_ow"
