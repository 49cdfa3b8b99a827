# Shared recipe of every shapes_ow model: 128 px images, LSJ, AdamW, Mask2Former losses.
MODEL:
  META_ARCHITECTURE: "Hyp2Former"
  DEVICE: "cpu"              # CPU recipe; pass MODEL.DEVICE cuda on a GPU machine
  PIXEL_MEAN: [123.675, 116.280, 103.530]  # ImageNet RGB mean (MobileNetV2 weights)
  PIXEL_STD: [58.395, 57.120, 57.375]
  BACKBONE:
    NAME: "build_mobilenet_v2_backbone"
  MOBILENET_V2:
    PRETRAINED: ""           # children set "fdet-offline" (ImageNet weights)
    NORM: "FrozenBN"
    FREEZE_AT: 1
  SEM_SEG_HEAD:
    NAME: "Hyp2FormerHead"
    IN_FEATURES: ["res2", "res3", "res4", "res5"]
    NUM_CLASSES: 28          # shapes_ow v2: 20 known things + 8 stuff
    IGNORE_VALUE: 255
    COMMON_STRIDE: 4
    CONVS_DIM: 128
    MASK_DIM: 128
    NORM: "GN"
    PIXEL_DECODER_NAME: "H2FMSDeformAttnPixelDecoder"
    DEFORMABLE_TRANSFORMER_ENCODER_IN_FEATURES: ["res3", "res4", "res5"]
    DEFORMABLE_TRANSFORMER_ENCODER_N_HEADS: 4
    DEFORMABLE_TRANSFORMER_ENCODER_DIM_FEEDFORWARD: 512
    TRANSFORMER_ENC_LAYERS: 2
  HYP2FORMER:
    MINING:
      BETA: 1.0              # the paper's rule for a small class set (Cityscapes: 1; COCO: 4)
  MASK_FORMER:
    TRANSFORMER_DECODER_NAME: "H2FMaskedTransformerDecoder"
    TRANSFORMER_IN_FEATURE: "multi_scale_pixel_decoder"
    DEEP_SUPERVISION: True
    NO_OBJECT_WEIGHT: 0.1
    CLASS_WEIGHT: 2.0
    MASK_WEIGHT: 5.0
    DICE_WEIGHT: 5.0
    HIDDEN_DIM: 128
    NUM_OBJECT_QUERIES: 20
    NHEADS: 4
    DROPOUT: 0.0
    DIM_FEEDFORWARD: 512
    DEC_LAYERS: 4            # 3 masked-attention layers + the learnable-query prediction
    PRE_NORM: False
    SIZE_DIVISIBILITY: 32
    TRAIN_NUM_POINTS: 1024
    OVERSAMPLE_RATIO: 3.0
    IMPORTANCE_SAMPLE_RATIO: 0.75
    TEST:
      PANOPTIC_ON: True
      OBJECT_MASK_THRESHOLD: 0.8
      OVERLAP_THRESHOLD: 0.8
DATASETS:
  TRAIN: ("shapes_ow_train",)
  TEST: ("shapes_ow_val_closed",)
INPUT:
  FORMAT: "RGB"
  DATASET_MAPPER_NAME: "PanopticDatasetMapper"
  IMAGE_SIZE: 128
  MIN_SCALE: 0.75
  MAX_SCALE: 1.5
  MIN_SIZE_TEST: 128
  MAX_SIZE_TEST: 512
SOLVER:
  OPTIMIZER: "ADAMW"
  IMS_PER_BATCH: 8
  BASE_LR: 0.0003
  WEIGHT_DECAY: 0.05
  WEIGHT_DECAY_NORM: 0.0
  WEIGHT_DECAY_EMBED: 0.0
  BACKBONE_MULTIPLIER: 0.1
  LR_SCHEDULER_NAME: "WarmupCosineLR"
  WARMUP_ITERS: 100
  WARMUP_FACTOR: 0.01
  CHECKPOINT_PERIOD: 500
  CLIP_GRADIENTS:
    ENABLED: True
    CLIP_TYPE: "full_model"
    CLIP_VALUE: 0.01
    NORM_TYPE: 2.0
TEST:
  EVAL_PERIOD: 0
DATALOADER:
  NUM_WORKERS: 1
  FILTER_EMPTY_ANNOTATIONS: False
SEED: 42
VERSION: 2
