# Hyp2Former R50 under EOPSN's K=5 COCO protocol (Hwang et al., CVPR 2021): the unknown classes of
# hyp2former/data/splits/eopsn_unknown_k5.txt, every training image kept with them VOID, every val
# image scored; the evaluator prints EOPSN's known things / unknown things / stuff PQ.
# Prepare: python datasets/prepare_coco_openworld.py --protocol eopsn_k5
_BASE_: "../hyp2former_R50_ow.yaml"
MODEL:
  SEM_SEG_HEAD:
    NUM_CLASSES: 129         # 133 - the protocol's unknown classes
  HYP2FORMER:
    HIERARCHY: ""            # from the dataset metadata: coco_eopsn_k5_h4.yaml
DATASETS:
  TRAIN: ("coco_2017_train_panoptic_eopsn_k5",)
  TEST: ("coco_2017_val_panoptic_eopsn_k5",)
OUTPUT_DIR: "output/coco/eopsn/hyp2former_R50_k5"
