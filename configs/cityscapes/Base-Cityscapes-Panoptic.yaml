# Paper recipe on Cityscapes fine (Tables 1, 2, 5-7): ResNet-50, Q = 100, 512x1024 crops of
# multi-scale resized images, colour jitter; global batch 96 with lr 6e-4 (linear scaling
# from 16 / 1e-4). Data: Hyp2Former's `cityscapes_fine_panoptic_*_ow` and Lost&Found registrations (prepare
# with cityscapesscripts' createPanopticImgs, see datasets/README.md).
_BASE_: "../coco/Base-COCO-Panoptic-OW.yaml"
MODEL:
  SEM_SEG_HEAD:
    NUM_CLASSES: 19
  MASK_FORMER:
    TEST:
      OBJECT_MASK_THRESHOLD: 0.8
      OVERLAP_THRESHOLD: 0.8
  HYP2FORMER:
    MINING:
      BETA: 1.0              # the paper's beta for Cityscapes
DATASETS:
  TRAIN: ("cityscapes_fine_panoptic_train_ow",)
  TEST: ("cityscapes_fine_panoptic_val_ow", "lostandfound_test_panoptic_all_obstacles")
SOLVER:
  IMS_PER_BATCH: 96
  BASE_LR: 0.0006
  MAX_ITER: 15000            # Mask2Former's Cityscapes epochs (90k iterations at batch 16) at batch 96
  STEPS: ()
  LR_SCHEDULER_NAME: "WarmupCosineLR"
  WARMUP_ITERS: 0
INPUT:
  AUGMENTATION: "multiscale_crop"
  MIN_SIZE_TRAIN: (512, 768, 1024, 1280, 1536, 1792, 2048)
  MIN_SIZE_TRAIN_SAMPLING: "choice"
  MAX_SIZE_TRAIN: 4096
  MIN_SIZE_TEST: 1024
  MAX_SIZE_TEST: 2048
  CROP:
    ENABLED: True
    TYPE: "absolute"
    SIZE: (512, 1024)
  COLOR_AUG_SSD: True
  FORMAT: "RGB"
