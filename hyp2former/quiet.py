"""Known third-party notices that say nothing to a Hyp2Former user, silenced at import.

* fvcore scripts a few functions with ``torch.jit.script`` when detectron2 imports it, and torch
  warns that ``torch.jit.script`` is deprecated (a ``FutureWarning`` per function): filtered only
  while ``hyp2former`` imports its dependencies (:func:`importing_dependencies`), so a user's own
  ``torch.jit.script`` still warns.
* ``torch.utils.cpp_extension`` logs "No CUDA runtime is found" on a CPU-only machine: dropped
  by a filter on that logger (:func:`drop_cpu_only_cuda_notice`), which passes every other record.

``import hyp2former`` does both. A script that imports detectron2 itself imports this module
first (``import hyp2former.quiet``, its own isort section before the third-party imports), so
that fvcore is first imported inside the quiet block.
"""

from __future__ import annotations

import contextlib
import logging
import warnings
from collections.abc import Iterator

__all__ = ["drop_cpu_only_cuda_notice", "importing_dependencies"]

JIT_SCRIPT_DEPRECATED = r"`torch\.jit\.script` is deprecated"
CUDA_NOTICE = "No CUDA runtime is found"


@contextlib.contextmanager
def importing_dependencies() -> Iterator[None]:
    """Within the block, fvcore's import-time ``torch.jit.script`` warnings are not shown."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=JIT_SCRIPT_DEPRECATED, category=FutureWarning)
        yield


class _DropCudaNotice(logging.Filter):
    def filter(self, record: logging.LogRecord) -> bool:
        return CUDA_NOTICE not in record.getMessage()


def drop_cpu_only_cuda_notice() -> None:
    """Drop torch's "No CUDA runtime is found" log record (idempotent)."""
    log = logging.getLogger("torch.utils.cpp_extension")
    if not any(isinstance(f, _DropCudaNotice) for f in log.filters):
        log.addFilter(_DropCudaNotice())
