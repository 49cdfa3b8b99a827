# The Hyp2Former recipe (hyp2former_mnv2.yaml) on the long schedule of
# mask2former_mnv2_long.yaml: 20,000 iterations, val_open_tune evaluated every 2,500 at the
# object threshold 0.3 (closed mode). Only the schedule and the evaluation differ from the
# 5,000-iteration recipe. Trained with seed 42 it is the zoo's shapes_ow/hyp2former_mnv2.
_BASE_: "hyp2former_mnv2.yaml"
MODEL:
  MASK_FORMER:
    TEST:
      OBJECT_MASK_THRESHOLD: 0.3
SOLVER:
  MAX_ITER: 20000
  CHECKPOINT_PERIOD: 500
DATASETS:
  TEST: ("shapes_ow_val_open_tune",)
TEST:
  EVAL_PERIOD: 2500
OUTPUT_DIR: "output/shapes_ow/hyp2former_mnv2_long"
