"""``zoo://`` as a detectron2 path: the packaged zoo files through ``PathManager``.

* ``zoo://NAME`` is the model's weights (``model_final_fp16.pth``): ``MODEL.WEIGHTS``,
  ``DetectionCheckpointer.load`` and ``DefaultPredictor`` read it as any other path;
* ``zoo://NAME/FILE`` is a file of the model's folder, e.g. ``zoo://NAME/config.yaml`` for
  ``cfg.merge_from_file`` (``tools/train_net.py --config-file zoo://NAME`` means that file).

The handler is registered with detectron2's ``PathManager``, fvcore's and iopath's global ones
when ``hyp2former`` is imported (:func:`register_zoo_handler`, idempotent).
"""

from __future__ import annotations

from pathlib import Path
from typing import IO, Any

from iopath.common.file_io import PathHandler

from hyp2former_eval.user_errors import MissingInputError

__all__ = ["PREFIX", "ZooPathHandler", "check_config_file", "check_weights", "register_zoo_handler", "resolve"]

PREFIX = "zoo://"
ROOT = Path(__file__).resolve().parent / "checkpoints"
WEIGHTS_FILE = "model_final_fp16.pth"


def folder(name: str) -> Path:
    """The folder of zoo model ``name`` (``/`` in the name becomes ``__``)."""
    return ROOT / name.replace("/", "__")


def list_models() -> list[str]:
    """Names of the models whose folder holds a config and weights."""
    if not ROOT.is_dir():
        return []
    return sorted(p.name.replace("__", "/") for p in ROOT.iterdir()
                  if (p / "config.yaml").is_file() and (p / WEIGHTS_FILE).is_file())


def resolve(uri: str) -> Path:
    """The local file a ``zoo://`` path names.

    Raises:
        FileNotFoundError: no such model or file; the message lists the models.
    """
    if not uri.startswith(PREFIX):
        raise ValueError(f"{uri!r} is not a {PREFIX} path")
    rest = uri[len(PREFIX):].strip("/")
    if (folder(rest) / "config.yaml").is_file():
        path = folder(rest) / WEIGHTS_FILE
    else:
        name, _, file = rest.rpartition("/")
        path = folder(name) / file
        if not name or not (folder(name) / "config.yaml").is_file():
            raise MissingInputError(f"{uri}: no zoo model of that name; available: {list_models()} "
                                    f"(zoo://NAME is the weights, zoo://NAME/config.yaml the config)")
    if not path.is_file():
        raise FileNotFoundError(f"{uri}: the zoo model has no file {path.name} ({path})")
    return path


def check_config_file(path: str) -> None:
    """A ``zoo://NAME/config.yaml`` that names no zoo model is an error listing the zoo's names
    (before detectron2's ``Config file ... does not exist!`` assertion); other paths pass."""
    if path.startswith(PREFIX):
        resolve(path)


def check_weights(weights: str) -> None:
    """``MODEL.WEIGHTS`` names something that exists: a local file, a ``zoo://`` model, or a
    remote path detectron2 fetches (``detectron2://``, ``https://``); ``""`` is random weights.

    Raises:
        MissingInputError: a local file or zoo model that does not exist (the message names the
            path and the key), before any model is built.
    """
    weights = str(weights or "")
    if weights.startswith(PREFIX):
        try:
            resolve(weights)
        except FileNotFoundError as e:
            raise MissingInputError(f"MODEL.WEIGHTS {e}") from e
    elif weights and "://" not in weights and not Path(weights).is_file():
        raise MissingInputError(f"MODEL.WEIGHTS {weights} does not exist (looked in {Path.cwd()}); set MODEL.WEIGHTS "
                                "to a checkpoint file, zoo://NAME, or '' for random weights")


class ZooPathHandler(PathHandler):
    """iopath handler of ``zoo://`` (read-only)."""

    def _get_supported_prefixes(self) -> list[str]:
        return [PREFIX]

    def _get_local_path(self, path: str, force: bool = False, **kwargs: Any) -> str:
        self._check_kwargs(kwargs)
        return str(resolve(path))

    def _open(self, path: str, mode: str = "r", buffering: int = -1, **kwargs: Any) -> IO[Any]:
        self._check_kwargs(kwargs)
        if any(m in mode for m in "wax+"):
            raise PermissionError(f"{path}: zoo files are read-only (mode {mode!r})")
        return open(resolve(path), mode, buffering=buffering)

    def _exists(self, path: str, **kwargs: Any) -> bool:
        self._check_kwargs(kwargs)
        try:
            resolve(path)
        except FileNotFoundError:
            return False
        return True

    def _isfile(self, path: str, **kwargs: Any) -> bool:
        return self._exists(path, **kwargs)

    def _isdir(self, path: str, **kwargs: Any) -> bool:
        self._check_kwargs(kwargs)
        return False


def register_zoo_handler() -> None:
    """Register :class:`ZooPathHandler` with detectron2's, fvcore's and iopath's global path
    managers (once each)."""
    from detectron2.utils.file_io import PathManager
    from fvcore.common.file_io import PathManager as FvcorePathManager
    from iopath.common.file_io import g_pathmgr

    for manager in (PathManager, FvcorePathManager, g_pathmgr):
        if PREFIX not in manager._path_handlers:  # noqa: SLF001  (iopath has no public lookup)
            manager.register_handler(ZooPathHandler())
