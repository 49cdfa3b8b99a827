"""Start one training process per GPU, or per CPU "slot", on one or several machines.

detectron2 0.6's ``launch`` insists on CUDA and NCCL; this one picks the backend from the
hardware: NCCL when CUDA is available, gloo otherwise (CPU processes), so that
``tools/train_net.py --num-gpus 2`` (or ``--num-processes 2``) runs on a laptop as two
processes. Every process joins the global group and its machine's local group (detectron2's
``comm.get_local_rank`` / ``get_local_size`` read it).

On CPU, gradients are averaged by ``DistributedDataParallel`` over gloo; MobileNetV2's
``SyncBN`` (``hyp2former.modeling.sync_batchnorm``) synchronises its statistics over gloo too
(the shapes recipe uses FrozenBN in the backbone and GroupNorm in the head, which do not depend
on the batch).
"""

from __future__ import annotations

import logging
import socket
from collections.abc import Callable
from datetime import timedelta

import torch
import torch.distributed as dist
import torch.multiprocessing as mp
from detectron2.utils import comm

__all__ = ["launch", "free_local_url"]

logger = logging.getLogger(__name__)
TIMEOUT = timedelta(minutes=30)


def free_local_url() -> str:
    """``tcp://127.0.0.1:<a free port>`` for a single-machine group."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp://127.0.0.1:{s.getsockname()[1]}"


def launch(main_func: Callable, num_processes: int, num_machines: int = 1, machine_rank: int = 0,
           dist_url: str | None = "auto", args: tuple = (), backend: str | None = None) -> object:
    """Run ``main_func(*args)`` in ``num_processes`` processes on each of ``num_machines``.

    Args:
        num_processes: processes on this machine (GPUs, or CPU processes without CUDA).
        num_machines, machine_rank: the multi-machine layout; this machine's index.
        dist_url: the rendezvous (``tcp://HOST:PORT`` of machine 0); ``auto`` picks a free
            local port (one machine only).
        backend: ``nccl`` / ``gloo``; default: NCCL with CUDA, gloo without.

    Returns:
        ``main_func``'s result when a single process runs it in this process; else ``None``.
    """
    if num_processes < 1 or num_machines < 1 or not 0 <= machine_rank < num_machines:
        raise ValueError(f"bad process layout: {num_processes} processes x {num_machines} machines, "
                         f"machine rank {machine_rank}")
    world = num_processes * num_machines
    if world == 1:
        return main_func(*args)
    if dist_url in (None, "auto"):
        if num_machines > 1:
            raise ValueError("--dist-url auto works on one machine; give machine 0's tcp://HOST:PORT")
        dist_url = free_local_url()
    backend = backend or ("nccl" if torch.cuda.is_available() else "gloo")
    if backend == "nccl" and torch.cuda.device_count() < num_processes:
        raise ValueError(f"{num_processes} NCCL processes need as many GPUs, {torch.cuda.device_count()} found")
    mp.start_processes(_worker, nprocs=num_processes, start_method="spawn", join=True,
                       args=(main_func, world, num_processes, num_machines, machine_rank, dist_url, args, backend))
    return None


def _worker(local_rank: int, main_func: Callable, world: int, num_processes: int, num_machines: int,
            machine_rank: int, dist_url: str, args: tuple, backend: str) -> None:
    rank = machine_rank * num_processes + local_rank
    if backend == "nccl":
        torch.cuda.set_device(local_rank)
    dist.init_process_group(backend, init_method=dist_url, world_size=world, rank=rank, timeout=TIMEOUT)
    for m in range(num_machines):  # every process creates every group, in the same order
        group = dist.new_group(list(range(m * num_processes, (m + 1) * num_processes)))
        if m == machine_rank:
            comm._LOCAL_PROCESS_GROUP = group  # noqa: SLF001  (detectron2 0.6 reads the local group here)
    comm.synchronize()
    try:
        main_func(*args)
    finally:
        dist.destroy_process_group()
