"""The data files that ship inside the ``hyp2former`` package (hierarchies, class lists, protocols,
category tables), found without importing it: ``import hyp2former`` loads torch."""

from __future__ import annotations

import importlib.util
from pathlib import Path

__all__ = ["packaged"]


def packaged(*parts: str) -> Path:
    """``hyp2former/data/<parts>`` of the installed ``hyp2former`` (the path; it may not exist)."""
    spec = importlib.util.find_spec("hyp2former")
    if spec is None or not spec.submodule_search_locations:
        raise FileNotFoundError("the hyp2former package is not installed: its packaged data files are not found")
    return Path(list(spec.submodule_search_locations)[0]).joinpath("data", *parts)
