#!/bin/bash
# Finish one s43 run: its training process ($2) was started by a driver that was stopped, so
# let paper_tables.py resume it (0 iterations left: it records train_done.json), then evaluate it.
cd /work/main
run=$1; pid=$2
while kill -0 $pid 2>/dev/null; do sleep 5; done
.venv/bin/python -W ignore tools/paper_tables.py --runs $run --train-only
.venv/bin/python -W ignore - <<PY
import sys; sys.path.insert(0, "tools"); sys.argv = ["paper_tables.py"]
import importlib.util
from pathlib import Path
spec = importlib.util.spec_from_file_location("paper_tables", "tools/paper_tables.py"); pt = importlib.util.module_from_spec(spec)
sys.modules["paper_tables"] = pt; spec.loader.exec_module(pt)
import hyp2former  # noqa
runs, tables = pt.load_plan(Path("docs/paper_tables/plan.yaml"))
run = next(r for r in runs if r.name == "$run")
pt.evaluate_run(run, tables, Path("output/paper_tables") / run.name, Path("docs/paper_tables"))
print("[finish] evaluated", run.name)
PY
