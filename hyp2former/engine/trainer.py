"""Hyp2Former's trainer: detectron2's ``DefaultTrainer`` with exact resume, mixed precision and
CPU-friendly process groups.

What detectron2 0.6 leaves out, and this trainer adds:

* **Exact resume.** The checkpoint's ``trainer`` entry holds the optimizer state (AdamW moments
  and the current learning rates), the grad scaler's state, the iteration and the hooks' states
  (the LR scheduler). The data come from :class:`~.train_loader.TrainStream`, which starts at
  the resumed iteration and maps every sample with generators seeded by its stream position;
  the matcher's and the losses' random points come from a per-sample seed of that position
  (the same on any rank), any other model randomness from a seed per iteration and rank.
  A run killed at any iteration and resumed ends with the uninterrupted run's weights, and
  loses at most the iterations since its last checkpoint.
* **Clear resume errors.** A ``last_checkpoint`` whose target is missing, truncated or corrupt
  raises :class:`CheckpointError` naming the file, never a silent fresh start.
* **Mixed precision** (``SOLVER.AMP.ENABLED``, ``SOLVER.AMP.PRECISION``): fp16 with a grad
  scaler or bf16 on CUDA, bf16 autocast on CPU; the hyperbolic maths, the matcher's costs and
  the deformable attention's sampling run in fp32 islands.
* **Non-finite losses** stop training with a message naming each non-finite loss term (and,
  for ``L_hyp``, its positive and negative parts) and the iteration.
* **Process groups on CPU.** ``DistributedDataParallel`` without ``device_ids`` on CPU (gloo).
"""

from __future__ import annotations

import logging
import random
import time
import weakref
from pathlib import Path

import numpy as np
import torch
from detectron2.checkpoint import DetectionCheckpointer
from detectron2.data import DatasetCatalog, build_detection_test_loader
from detectron2.engine import DefaultTrainer, SimpleTrainer, TrainerBase
from detectron2.utils import comm
from detectron2.utils.env import seed_all_rng
from detectron2.utils.logger import setup_logger
from torch.nn.parallel import DistributedDataParallel

from hyp2former_eval.user_errors import UserInputError, is_user_error

from ..data import build_mapper
from ..evaluation import build_evaluator
from ..model_zoo import load_checkpoint
from ..solver import build_optimizer
from .train_loader import build_train_stream_loader, sample_seed

__all__ = ["CheckpointError", "StepTrainer", "Trainer", "amp_settings"]

logger = logging.getLogger(__name__)
TRAIN_LOOP_LOGGER = "detectron2.engine.train_loop"  # logs "Exception during training:" with the traceback


class QuietUserErrors(logging.Filter):
    """Drops detectron2's "Exception during training" record (its whole traceback) when the
    exception is bad input (:func:`~hyp2former_eval.user_errors.is_user_error`): the tool shows it as
    one ``error:`` line, ``--debug`` with its traceback. Every other exception keeps its record."""

    def filter(self, record: logging.LogRecord) -> bool:
        exc = record.exc_info[1] if record.exc_info else None
        return not (exc is not None and is_user_error(exc) and record.getMessage().startswith("Exception during"))


if not any(isinstance(f, QuietUserErrors) for f in logging.getLogger(TRAIN_LOOP_LOGGER).filters):
    logging.getLogger(TRAIN_LOOP_LOGGER).addFilter(QuietUserErrors())
MODEL_SEED_SALT = 0x5EED  # keeps the model's per-iteration seeds apart from the data stream's


class CheckpointError(UserInputError, RuntimeError):
    """A checkpoint to resume from cannot be used; the message names the file."""


def amp_settings(cfg) -> tuple[bool, torch.dtype, bool]:
    """``(enabled, dtype, use_grad_scaler)`` from ``SOLVER.AMP`` and ``MODEL.DEVICE``.

    ``SOLVER.AMP.PRECISION``: ``auto`` (fp16 with a grad scaler on CUDA, bf16 on CPU),
    ``float16`` (CUDA only) or ``bfloat16``.
    """
    enabled = bool(cfg.SOLVER.AMP.ENABLED)
    cuda = str(cfg.MODEL.DEVICE).startswith("cuda")
    precision = cfg.SOLVER.AMP.PRECISION
    if precision == "auto":
        precision = "float16" if cuda else "bfloat16"
    if precision == "float16" and not cuda and enabled:
        raise ValueError("SOLVER.AMP.PRECISION float16 needs MODEL.DEVICE cuda; on CPU use bfloat16 (or auto)")
    dtype = torch.float16 if precision == "float16" else torch.bfloat16
    return enabled, dtype, enabled and dtype == torch.float16


class StepTrainer(SimpleTrainer):
    """One training iteration: seeded model randomness, optional autocast (+ grad scaler),
    named non-finite losses. The data iterator starts on the first step, so the loader can be
    replaced (:meth:`set_data_loader`) after a resume without starting workers twice."""

    def __init__(self, model, data_loader, optimizer, seed: int, amp: tuple[bool, torch.dtype, bool]) -> None:
        TrainerBase.__init__(self)
        model.train()
        self.model, self.data_loader, self.optimizer = model, data_loader, optimizer
        self._data_loader_iter = None
        self.seed = seed
        self.amp_enabled, self.amp_dtype, scaler = amp
        self.grad_scaler = torch.amp.GradScaler("cuda") if scaler else None

    def set_data_loader(self, data_loader) -> None:
        self.data_loader, self._data_loader_iter = data_loader, None

    def _seed_iteration(self) -> None:
        s = sample_seed(self.seed ^ MODEL_SEED_SALT, self.iter * comm.get_world_size() + comm.get_rank())
        random.seed(s)
        np.random.seed(s)
        torch.manual_seed(s)

    def run_step(self) -> None:
        assert self.model.training, "[StepTrainer] model was changed to eval mode!"
        start = time.perf_counter()
        if self._data_loader_iter is None:
            self._data_loader_iter = iter(self.data_loader)
        data = next(self._data_loader_iter)
        data_time = time.perf_counter() - start
        self._seed_iteration()
        core = self.model.module if isinstance(self.model, DistributedDataParallel) else self.model
        for m in core.modules():
            if hasattr(m, "clear_diagnostics"):
                m.clear_diagnostics()
        device = next(core.parameters()).device.type
        with torch.autocast(device_type=device, dtype=self.amp_dtype, enabled=self.amp_enabled):
            loss_dict = self.model(data)
        losses = sum(loss_dict.values())
        if not torch.isfinite(losses):
            raise FloatingPointError(non_finite_message(loss_dict, core, self.iter))
        self.optimizer.zero_grad()
        if self.grad_scaler is not None:
            self.grad_scaler.scale(losses).backward()
            self._write_metrics(loss_dict, data_time)
            self.grad_scaler.step(self.optimizer)
            self.grad_scaler.update()
        else:
            losses.backward()
            self._write_metrics(loss_dict, data_time)
            self.optimizer.step()

    def state_dict(self) -> dict:
        ret = {"optimizer": self.optimizer.state_dict()}
        if self.grad_scaler is not None:
            ret["grad_scaler"] = self.grad_scaler.state_dict()
        return ret

    def load_state_dict(self, state: dict) -> None:
        self.optimizer.load_state_dict(state["optimizer"])
        if self.grad_scaler is not None and "grad_scaler" in state:
            self.grad_scaler.load_state_dict(state["grad_scaler"])


def non_finite_message(loss_dict: dict, model, iteration: int) -> str:
    bad = {k: float(v) for k, v in loss_dict.items() if not torch.isfinite(v)}
    lines = [f"non-finite loss at iteration {iteration}: " + ", ".join(f"{k} = {v}" for k, v in bad.items())]
    for m in model.modules():
        terms = getattr(m, "last_terms", None)
        if terms:
            names = ["loss_hyp"] + [f"loss_hyp_{i}" for i in range(len(terms) - 1)]
            for name, (pos, neg) in zip(names, terms):
                if name in bad:
                    lines.append(f"  {name} = L_hyp positive term {float(pos)} + negative term {float(neg)}")
    lines.append("(all terms: " + ", ".join(f"{k} {float(v):.4g}" for k, v in loss_dict.items()) + ")")
    return "\n".join(lines)


class Trainer(DefaultTrainer):
    """``DefaultTrainer`` with Hyp2Former's builders and the additions of the module docstring."""

    def __init__(self, cfg) -> None:
        TrainerBase.__init__(self)
        if not logging.getLogger("detectron2").isEnabledFor(logging.INFO):
            setup_logger()
        self.cfg = cfg
        self.seed = cfg.SEED if cfg.SEED >= 0 else 0
        seed_all_rng(self.seed)  # the same initial weights on every rank and in every run of a config
        model = self.build_model(cfg)
        optimizer = self.build_optimizer(cfg, model)
        if comm.get_world_size() > 1:
            on_cuda = str(cfg.MODEL.DEVICE).startswith("cuda")
            model = DistributedDataParallel(model, device_ids=[comm.get_local_rank()] if on_cuda else None,
                                            broadcast_buffers=False)
        self._trainer = StepTrainer(model, None, optimizer, self.seed, amp_settings(cfg))
        self._trainer.set_data_loader(self.build_train_loader(cfg, start_iter=0))
        self.scheduler = self.build_lr_scheduler(cfg, optimizer)
        self.checkpointer = DetectionCheckpointer(model, cfg.OUTPUT_DIR, trainer=weakref.proxy(self))
        self.start_iter = 0
        self.max_iter = cfg.SOLVER.MAX_ITER
        self.register_hooks(self.build_hooks())

    # ------------------------------------------------------------------ builders
    @classmethod
    def build_train_loader(cls, cfg, start_iter: int = 0):
        dicts = [d for name in cfg.DATASETS.TRAIN for d in DatasetCatalog.get(name)]
        return build_train_stream_loader(
            dicts, build_mapper(cfg, True), cfg.SEED if cfg.SEED >= 0 else 0, cfg.SOLVER.IMS_PER_BATCH,
            cfg.DATALOADER.NUM_WORKERS, comm.get_rank(), comm.get_world_size(), start_batch=start_iter)

    @classmethod
    def build_test_loader(cls, cfg, dataset_name):
        return build_detection_test_loader(cfg, dataset_name, mapper=build_mapper(cfg, False))

    @classmethod
    def build_evaluator(cls, cfg, dataset_name, output_folder=None):
        return build_evaluator(cfg, dataset_name, output_folder)

    @classmethod
    def build_optimizer(cls, cfg, model):
        return build_optimizer(cfg, model)

    # ------------------------------------------------------------------ checkpoints
    def state_dict(self) -> dict:
        ret = super().state_dict()  # iteration, hooks (LR scheduler)
        ret["_trainer"] = self._trainer.state_dict()
        return ret

    def load_state_dict(self, state: dict) -> None:
        super().load_state_dict(state)
        if "_trainer" not in state:
            raise CheckpointError("the checkpoint has no optimizer state (written by another trainer?): "
                                  "it cannot resume a run exactly")
        self._trainer.load_state_dict(state["_trainer"])

    def train(self):
        """detectron2's training loop; returns the results of the last evaluation (the one at the
        end of training; ``None`` without ``DATASETS.TEST``), which detectron2 0.6's ``train``
        returns only when ``TEST.EXPECTED_RESULTS`` is set."""
        res = super().train()
        return res if res is not None else getattr(self, "_last_eval_results", None)

    def resume_or_load(self, resume: bool = True) -> None:
        """Resume from ``OUTPUT_DIR/last_checkpoint`` (exactly), or load ``MODEL.WEIGHTS``.

        Raises:
            CheckpointError: ``last_checkpoint`` names a file that is missing, truncated or
                not a checkpoint of this model.
        """
        ckpt = self.checkpointer
        if resume and ckpt.has_checkpoint():
            path = ckpt.get_checkpoint_file()
            if not Path(path).is_file():
                raise CheckpointError(f"{Path(self.cfg.OUTPUT_DIR) / 'last_checkpoint'} names {path}, which does "
                                      "not exist: restore it, or edit last_checkpoint to name an intact checkpoint")
            try:
                ckpt.load(path)
            except CheckpointError:
                raise
            except Exception as e:  # torch.load / state-dict errors: a truncated or foreign file
                raise CheckpointError(f"cannot resume from {path} ({type(e).__name__}: {e}); the file is truncated "
                                      "or corrupt: delete it and point last_checkpoint at the previous one") from e
            self.start_iter = self.iter + 1
            self._trainer.set_data_loader(self.build_train_loader(self.cfg, start_iter=self.start_iter))
            logger.info("resumed from %s at iteration %d", path, self.start_iter)
            return
        model = self._trainer.model
        load_checkpoint(model.module if isinstance(model, DistributedDataParallel) else model, self.cfg.MODEL.WEIGHTS)
