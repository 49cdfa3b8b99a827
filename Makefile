# Hyp2Former: the README's two commands are `make demo` and `make test`.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
export DETECTRON2_DATASETS ?= $(CURDIR)/datasets

.PHONY: setup demo demo-train paper-tables test lint bench clean-data

setup:  ## create .venv/ and install everything (idempotent: seconds when up to date)
	$(PYTHON) tools/setup_env.py --venv $(VENV)

# OpenMP threads sleep instead of spinning while they wait (unless OMP_WAIT_POLICY is set): on
# a machine that other jobs share, spinning threads slow every stage of the demo many times over.
demo: setup  ## evaluate the model zoo on shapes_ow val_closed and draw it -> output/demo/
	OMP_WAIT_POLICY=$${OMP_WAIT_POLICY:-PASSIVE} $(PY) -W ignore tools/zoo_eval.py --output output/demo

demo-train: setup  ## a ~15 min CPU training run, then its loss / PQ curve
	$(PY) -W ignore tools/train_net.py --config-file configs/shapes_ow/demo_train.yaml
	$(PY) tools/plot_training.py output/shapes_ow/demo_train

paper-tables: setup  ## the paper's ablations on shapes_ow v2 (resumable; days on 2 CPU cores) -> docs/paper_tables/
	$(PY) -W ignore tools/paper_tables.py

lint: setup
	$(VENV)/bin/ruff check .

# Files run in parallel on every core (pytest-xdist; a file stays on one worker, so its shared
# fixtures are built once); the 20 slowest tests are listed at the end (docs/BENCHMARKS.md, "The test suite").
test: setup lint  ## ruff + the whole pytest suite (CPU)
	$(PY) -m pytest -q -n auto --dist loadfile --durations=20 tests

bench: setup  ## benchmarks (tables on stdout, JSON in output/bench/)
	$(PY) -W ignore benchmarks/bench_train_step.py --json output/bench/train_step.json
	$(PY) -W ignore benchmarks/bench_mining.py --e2e-reps 15 --json output/bench/mining.json
	$(PY) -W ignore benchmarks/bench_cost_curves.py --json output/bench/cost_curves.json --figure output/bench/cost_curves.png
	$(PY) -W ignore benchmarks/bench_cap_route.py --json output/bench/cap_route.json
	$(PY) -W ignore benchmarks/bench_eval_passes.py --json output/bench/eval_passes.json
	$(PY) -W ignore benchmarks/bench_bootstrap.py --json output/bench/bootstrap.json
	$(PY) -W ignore benchmarks/bench_evaluator.py --json output/bench/evaluator.json
	$(PY) -W ignore benchmarks/bench_anomaly.py --json output/bench/anomaly.json
	$(PY) -W ignore benchmarks/bench_results_page.py --json output/bench/results_page.json
	$(PY) -W ignore benchmarks/bench_threads.py --json output/bench/threads.json
	$(PY) -W ignore benchmarks/bench_limit.py --models r50_512x1024 zoo_128 --reps 3 --compile --profile --json output/bench/limit.json
	$(PY) -W ignore benchmarks/bench_limit.py --models r50_1024x2048 --precision float32 --reps 3 --profile --json output/bench/limit_1024x2048.json
	$(PY) -W ignore benchmarks/bench_precision.py --json output/bench/precision.json
	$(PY) -W ignore benchmarks/bench_export.py --threads 2 --reps 7 --compile --json output/bench/export.json
	$(PY) -W ignore benchmarks/bench_onnx_options.py --reps 5 --json output/bench/onnx_options.json
	$(VENV)/bin/pip install -q "transformers>=4.40,<5"  # setup.py's `bench` extra: the HF Mask2Former compared with
	$(PY) -W ignore benchmarks/bench_inference_hf.py --reps 9 --warmup 1 --profile --json output/bench/inference_hf.json

clean-data:
	rm -rf $(DETECTRON2_DATASETS)/shapes_ow $(DETECTRON2_DATASETS)/shapes_ow.tmp
