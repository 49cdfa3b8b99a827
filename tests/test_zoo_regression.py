"""The regression gate of the project's own CI: every zoo model, on a fixed subset of its
validation splits, through the standalone evaluator, against the stored report."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from conftest import REPO
from hyp2former import model_zoo
from hyp2former.model_zoo.regression import TOLERANCE, regression_reports, stored_reports
from hyp2former_eval.gates import compare_reports

GATED = ("PQ_known", "PQ_known_th", "PQ_known_st", "PQ_unk")


@pytest.mark.parametrize("name", model_zoo.list_models())
def test_zoo_model_does_not_regress_on_its_subset(tmp_path, name):
    stored = stored_reports(name)
    assert stored, f"zoo model {name} has no regression.json (tools/package_zoo_model.py writes it)"
    reports = regression_reports(name, tmp_path)
    assert set(reports) == set(stored["reports"])
    for key, rep in reports.items():
        ref = stored["reports"][key]["percent"]
        keys = [k for k in GATED if k in ref and k in rep["percent"]]
        assert keys and not compare_reports(rep["percent"], ref, TOLERANCE, keys), (key, rep["percent"], ref)
    # The same gate through the command line, as another project's CI would call it.
    key = "val_closed/closed"
    inputs = reports[key]["inputs"]
    stored_file = tmp_path / "stored.json"
    stored_file.write_text(json.dumps({"percent": {k: stored["reports"][key]["percent"][k] for k in GATED[:3]}}))
    cmd = [sys.executable, "-m", "hyp2former_eval", "--gt-json", inputs["gt_json"], "--gt-folder",
           inputs["gt_folder"], "--pred-json", inputs["pred_json"], "--pred-folder", inputs["pred_folder"],
           "--unknown", "none", "--workers", "1", "--compare", str(stored_file), "--tolerance", str(TOLERANCE)]
    r = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    # ... and a gate that cannot hold fails, naming the metric.
    r = subprocess.run(cmd[:-4] + ["--min", "PQ_known=101"], cwd=REPO, capture_output=True, text=True, timeout=300)
    assert r.returncode == 1 and "PQ_known" in r.stderr
