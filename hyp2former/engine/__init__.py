"""Training: the trainer (exact resume, mixed precision, CPU process groups), its resumable data
stream, and the multi-process launcher."""

from .train_loader import TrainStream, build_train_stream_loader, sample_seed
from .trainer import CheckpointError, StepTrainer, Trainer, amp_settings

__all__ = ["CheckpointError", "StepTrainer", "Trainer", "TrainStream", "amp_settings", "build_train_stream_loader",
           "sample_seed"]
