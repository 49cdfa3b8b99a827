"""The runtime's bad-input error: an export folder it cannot use."""

from __future__ import annotations

from pathlib import Path

__all__ = ["EXPORT_COMMAND", "ModelFolderError", "folder_error"]

EXPORT_COMMAND = "python tools/export_model.py --config-file CONFIG --output FOLDER"


class ModelFolderError(ValueError):
    """An export folder the runtime cannot use: no or a malformed ``runtime.json``, a graph file
    missing or unreadable. The message names the file and the command that writes the folder
    (``python -m hyp2former_runtime`` prints it as one ``error:`` line, exit status 2)."""


def folder_error(path: Path, problem: str) -> ModelFolderError:
    """A :class:`ModelFolderError` about ``path`` naming the export command."""
    return ModelFolderError(f"{path}: {problem}; write the export folder again with {EXPORT_COMMAND}")
