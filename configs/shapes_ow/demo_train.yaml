# A short CPU run (about 15 minutes on 2 cores) that shows training work: loss and PQ curve
# (evaluated on val_closed every EVAL_PERIOD iterations). Not a zoo model.
_BASE_: "mask2former_mnv2.yaml"
SOLVER:
  MAX_ITER: 900
  CHECKPOINT_PERIOD: 300
TEST:
  EVAL_PERIOD: 300
OUTPUT_DIR: "output/shapes_ow/demo_train"
