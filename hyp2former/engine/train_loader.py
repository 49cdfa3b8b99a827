"""A training data stream that can start at any iteration and gives every process the same data
whatever the number of workers: the basis of exact resume and of multi-process training.

The stream of samples is detectron2's ``TrainingSampler`` order (one ``torch.Generator`` seeded
with the seed, a fresh ``randperm`` per epoch). Global batch ``b`` is stream positions
``[b·G, (b + 1)·G)`` with ``G`` the global batch size; rank ``r`` of ``R`` takes its
``G / R`` consecutive positions of it, so the union of the ranks' batches is the one-process
batch. The sample at position ``p`` is mapped (augmented) with the Python, NumPy and torch
random generators seeded from ``(seed, p)``: the same pixels in every worker, every process and
every resumed run. Data loader worker ``w`` of ``W`` produces the batches ``b ≡ w (mod W)``,
which PyTorch's loader returns round-robin, i.e. in order. Every mapped sample also carries
``sample_seed``, a seed from ``(seed, p)`` for the model's random mask points of that sample
(``hyp2former.modeling.point_sampling``), so those too do not depend on the batch or the rank.
"""

from __future__ import annotations

import random
from collections.abc import Callable, Iterator

import numpy as np
import torch
from torch.utils.data import DataLoader, IterableDataset, get_worker_info

__all__ = ["TrainStream", "build_train_stream_loader", "sample_seed"]


POINTS_SALT = 0x9017  # keeps the samples' point seeds apart from their augmentation seeds


def sample_seed(seed: int, position: int) -> int:
    """A 32-bit seed for stream position ``position`` (SplitMix64 of the pair)."""
    z = (seed * 0x9E3779B97F4A7C15 + position + 0x632BE59BD9B4E019) & 0xFFFFFFFFFFFFFFFF
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & 0xFFFFFFFFFFFFFFFF
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & 0xFFFFFFFFFFFFFFFF
    return (z ^ (z >> 31)) & 0xFFFFFFFF


class TrainStream(IterableDataset):
    """Infinite stream of mapped training samples of one rank, from batch ``start_batch`` on.

    Args:
        dicts: the dataset (list of detectron2 dataset dicts).
        mapper: dataset dict -> model input (may draw random numbers: it is seeded per sample).
        seed: the stream's seed (``SEED``; a run without one must pick one and keep it).
        global_batch: ``G``, images per iteration over all ranks.
        rank, world_size: this process's share.
        start_batch: the first global batch to produce (the resumed iteration).
    """

    def __init__(self, dicts: list[dict], mapper: Callable[[dict], dict | None], seed: int, global_batch: int,
                 rank: int = 0, world_size: int = 1, start_batch: int = 0) -> None:
        if global_batch % world_size:
            raise ValueError(f"SOLVER.IMS_PER_BATCH ({global_batch}) must be divisible by the number of "
                             f"processes ({world_size})")
        if not dicts:
            raise ValueError("the training dataset is empty")
        self.dicts, self.mapper, self.seed = dicts, mapper, int(seed)
        self.global_batch, self.rank, self.world_size = global_batch, rank, world_size
        self.per_rank = global_batch // world_size
        self.start_batch = start_batch

    def _order(self) -> Iterator[tuple[int, int]]:
        """(stream position, dataset index) from the first position of ``start_batch`` on."""
        n = len(self.dicts)
        g = torch.Generator()
        g.manual_seed(self.seed)
        start = self.start_batch * self.global_batch
        epoch = 0
        while (epoch + 1) * n <= start:  # replay the skipped epochs' permutations (cheap)
            torch.randperm(n, generator=g)
            epoch += 1
        while True:
            perm = torch.randperm(n, generator=g).tolist()
            for i, idx in enumerate(perm):
                pos = epoch * n + i
                if pos >= start:
                    yield pos, idx
            epoch += 1

    def map_position(self, position: int, index: int) -> dict:
        """The mapped sample at ``position`` (dataset index ``index``), seeded per sample."""
        s = sample_seed(self.seed, position)
        py_state, np_state, torch_state = random.getstate(), np.random.get_state(), torch.get_rng_state()
        random.seed(s)
        np.random.seed(s)
        torch.manual_seed(s)
        try:
            out = self.mapper(self.dicts[index])
        finally:
            random.setstate(py_state)
            np.random.set_state(np_state)
            torch.set_rng_state(torch_state)
        if out is None:
            raise ValueError(f"the mapper returned None for {self.dicts[index].get('file_name', index)}: the "
                             "exact-resume stream needs a sample at every position (filter the dataset instead)")
        out["sample_seed"] = sample_seed(self.seed ^ POINTS_SALT, position)
        return out

    def __iter__(self) -> Iterator[dict]:
        info = get_worker_info()
        worker, workers = (info.id, info.num_workers) if info is not None else (0, 1)
        lo = self.rank * self.per_rank
        for pos, idx in self._order():  # every worker walks the (cheap) index order ...
            batch, offset = divmod(pos, self.global_batch)
            # ... and maps only this rank's share of its own batches.
            if (batch - self.start_batch) % workers == worker and lo <= offset < lo + self.per_rank:
                yield self.map_position(pos, idx)


def _collate(batch: list[dict]) -> list[dict]:
    return batch


def build_train_stream_loader(dicts: list[dict], mapper: Callable[[dict], dict | None], seed: int,
                              global_batch: int, num_workers: int, rank: int = 0, world_size: int = 1,
                              start_batch: int = 0) -> DataLoader:
    """A loader yielding this rank's list of ``G / R`` samples per iteration, from ``start_batch``."""
    stream = TrainStream(dicts, mapper, seed, global_batch, rank, world_size, start_batch)
    return DataLoader(stream, batch_size=stream.per_rank, num_workers=num_workers, collate_fn=_collate,
                      persistent_workers=num_workers > 0)
