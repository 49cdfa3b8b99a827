"""Shared fixtures: a tiny shapes_ow copy and tiny model configs (CPU, seconds)."""

from __future__ import annotations

import logging
import os
import sys
from pathlib import Path

import pytest
import torch

torch.set_num_threads(1)
os.environ.setdefault("DETECTRON2_DATASETS", str(Path(__file__).resolve().parent.parent / "datasets"))

import hyp2former  # noqa: E402
from hyp2former.data import register_shapes_ow  # noqa: E402
from hyp2former.testing import TINY_PREFIX, TINY_SPEC, tiny_opts  # noqa: E402, F401  (the tests import them from here)

REPO = Path(__file__).resolve().parent.parent
# Real data the tests need, inside the repository (a clone has no ../shared).
TEST_DATA = REPO / "tests" / "data"
COCO_CATEGORIES = REPO / "hyp2former" / "data" / "coco" / "panoptic_coco_categories.json"


def _loggers() -> list[logging.Logger]:
    manager = logging.Logger.manager
    return [logging.getLogger()] + [lg for lg in list(manager.loggerDict.values()) if isinstance(lg, logging.Logger)]


@pytest.fixture(autouse=True)
def _no_logging_handler_outlives_its_test():
    """Handlers a test attached (detectron2's ``setup_logger`` binds one to the ``sys.stdout`` of
    the moment, which pytest closes after the test) are removed and closed after it, and
    ``setup_logger``'s cache is cleared so that the next test that calls it gets its own."""
    before = {id(lg): list(lg.handlers) for lg in _loggers()}
    yield
    for lg in _loggers():
        for h in list(lg.handlers):
            if h not in before.get(id(lg), ()):
                lg.removeHandler(h)
                h.close()
    d2_logger = sys.modules.get("detectron2.utils.logger")
    if d2_logger is not None and hasattr(d2_logger.setup_logger, "cache_clear"):
        d2_logger.setup_logger.cache_clear()


@pytest.fixture(scope="session")
def tiny_root(tmp_path_factory) -> Path:
    """The tiny shapes_ow copy, registered as ``shapes_ow_tiny_*`` and generated now (a test that
    reads its files without loading a split first finds them)."""
    from detectron2.data import DatasetCatalog

    root = tmp_path_factory.mktemp("data") / "shapes_ow_tiny"
    register_shapes_ow(TINY_PREFIX, root=root, spec=TINY_SPEC)
    for split, _ in TINY_SPEC.num_images:
        DatasetCatalog.get(f"{TINY_PREFIX}_{split}")
    return root


def tiny_cfg(extra: list[str] | None = None, base: str = "configs/shapes_ow/mask2former_mnv2.yaml"):
    return hyp2former.load_config(str(REPO / base), tiny_opts() + (extra or []))


def two_segment_instances(classes=(0, 25), size: int = 64):
    """GT ``Instances`` of a ``size``² image: a square of ``classes[0]`` and the rest as ``classes[1]``."""
    from detectron2.structures import BitMasks, Instances

    inst = Instances((size, size))
    inst.gt_classes = torch.tensor(list(classes))
    m = torch.zeros(2, size, size, dtype=torch.bool)
    m[0, 10:30, 10:30] = True
    m[1] = ~m[0]
    inst.gt_masks = BitMasks(m)
    return inst


def protocol_row(pq_unk: float, auroc: float) -> dict:
    """One evaluation row of ``owp.ROW_KEYS``, every value 1.0 but ``PQ_unk`` and ``AUROC_s``;
    its one held-out class ``star3`` has recall ``pq_unk``."""
    from hyp2former.experiments import protocol as owp

    r = {k: 1.0 for k in owp.ROW_KEYS}
    r.update(PQ_unk=pq_unk, AUROC_s=auroc, unknown_recall={"star3": pq_unk}, candidates={})
    return r


# The files that take longest (docs/BENCHMARKS.md, "The test suite"), slowest first: `make test` runs
# files on every core (pytest-xdist, --dist loadfile), and hands them out in this order, then every
# other file (most tests first, xdist's own order), so that the longest start first and the workers
# finish together. xdist alone orders files by their number of tests only: a one-test file of two
# minutes would start last, while the other worker idles.
SLOW_FILES_FIRST = ("test_real_benchmarks.py", "test_custom_dataset.py", "test_export.py",
                    "test_postprocess_hashes_hyp2former.py", "test_distributed.py", "test_tools.py",
                    "test_commands.py", "test_inference_speedups.py", "test_zoo_regression.py",
                    "test_postprocess_hashes.py", "test_resume.py", "test_zoo_user_paths.py",
                    "test_embedding_training.py", "test_anomaly_maps.py", "test_evaluate_cli.py")


def pytest_xdist_make_scheduler(config, log):
    """``--dist loadfile`` with :data:`SLOW_FILES_FIRST` handed out first (other modes: xdist's own)."""
    if config.getoption("dist") != "loadfile":
        return None
    from xdist.scheduler import LoadFileScheduling

    rank = {name: i for i, name in enumerate(SLOW_FILES_FIRST)}

    class SlowFilesFirst(LoadFileScheduling):
        def _assign_work_unit(self, node) -> None:
            # the queue is built (by number of tests) on the first assignment's eve; reorder it once
            if not getattr(self, "_slow_first", False):
                units = sorted(self.workqueue.items(), key=lambda kv: rank.get(Path(kv[0]).name, len(rank)))
                self.workqueue.clear()
                self.workqueue.update(units)
                self._slow_first = True
            super()._assign_work_unit(node)

    return SlowFilesFirst(config, log)


# Seconds per test file (setup + call + teardown, summed over the workers), printed at the end of
# every run beside --durations' slowest tests: docs/BENCHMARKS.md's "time by file" comes from it.
FILE_SECONDS: dict[str, float] = {}


def pytest_runtest_logreport(report) -> None:
    path = report.nodeid.split("::", 1)[0]
    FILE_SECONDS[path] = FILE_SECONDS.get(path, 0.0) + float(report.duration)


def pytest_terminal_summary(terminalreporter) -> None:
    if not FILE_SECONDS or hasattr(terminalreporter.config, "workerinput"):  # an xdist worker: the controller prints
        return
    ranked = sorted(FILE_SECONDS.items(), key=lambda kv: -kv[1])
    total = sum(FILE_SECONDS.values())
    terminalreporter.write_sep("=", f"time by file (s, summed over the workers; {total:.0f} in all)")
    for path, seconds in ranked[:15]:
        terminalreporter.write_line(f"{seconds:8.1f}  {path}")
    rest = ranked[15:]
    if rest:
        terminalreporter.write_line(f"{sum(s for _, s in rest):8.1f}  every other file ({len(rest)})")
