# The baseline recipe (mask2former_mnv2.yaml) on a long schedule: 20,000 iterations at
# batch 8 (40 epochs of shapes_ow train), the same cosine schedule stretched to it. The
# schedule is fixed in advance: the final checkpoint is the model, whatever the curve shows.
# In-training evaluation: val_open_tune (the tuning split) every 2,500 iterations, closed mode,
# at the object threshold tuned on val_open_tune for the 5,000-iteration pair (0.3,
# docs/paper_tables/tuning/zoo_*_object_threshold.json); its known-PQ curve says whether the
# run converged (gain < 0.5 PQ over the last quarter, 15,000 -> 20,000). Trained with seed 42
# it is the zoo's shapes_ow/mask2former_mnv2.
_BASE_: "mask2former_mnv2.yaml"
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
OUTPUT_DIR: "output/shapes_ow/mask2former_mnv2_long"
