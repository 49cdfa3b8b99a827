"""Imported by the command shims (``tools/*.py``, ``datasets/*.py``) before anything heavy: a
command line that asks for ``--help`` is answered from the command's own parser without loading
torch or detectron2 (``import hyp2former`` registers the model with detectron2, seconds here).

The command's module is the one the shim imports ``main`` from; it is imported with the
``__init__`` of every ``hyp2former`` package skipped (their registrations are not needed to
print the options) and its ``parser()`` formats the help; the process then exits with status 0.
A command module keeps its heavy imports inside the functions that run the work, so that this
import is light (``tests/test_commands.py`` runs every shim's ``--help`` with torch blocked).
Where that import fails for any reason, nothing is printed here and the shim goes on as usual.
``--help`` after ``--opts`` or ``--`` belongs to the config overrides and is left alone.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import re
import sys
from pathlib import Path

from .command import help_wanted

__all__ = ["answer_help", "help_wanted"]

STUBBED = "hyp2former"  # the package whose __init__ files are skipped


class _SkipInit(importlib.abc.Loader):
    def create_module(self, spec):
        return None

    def exec_module(self, module) -> None:  # a package whose __init__ is not run
        return None


class _StubPackages(importlib.abc.MetaPathFinder):
    """Finds the ``hyp2former`` packages as empty packages (their modules load as usual)."""

    def find_spec(self, name, path=None, target=None):
        if name != STUBBED and not name.startswith(STUBBED + "."):
            return None
        spec = None
        for finder in sys.meta_path:  # the finders after this one (an editable install has its own)
            if finder is not self and hasattr(finder, "find_spec"):
                spec = finder.find_spec(name, path, target)
                if spec is not None:
                    break
        if spec is None or spec.submodule_search_locations is None:
            return None  # a plain module: the usual loader
        stub = importlib.machinery.ModuleSpec(name, _SkipInit(), is_package=True)
        stub.submodule_search_locations = list(spec.submodule_search_locations)
        return stub


def _command_module(shim: str) -> str | None:
    try:
        text = Path(shim).read_text()
    except OSError:
        return None
    m = re.search(r"^from ([\w.]+) import main$", text, flags=re.M)
    return m.group(1) if m else None


def answer_help(argv: list[str] | None = None, shim: str | None = None) -> None:
    """If ``argv`` (default ``sys.argv[1:]``) asks for help, print the help of the command the
    shim ``shim`` (default ``sys.argv[0]``) runs and exit 0; else (or if that fails) return."""
    argv = sys.argv[1:] if argv is None else argv
    if not help_wanted(argv):
        return
    module = _command_module(sys.argv[0] if shim is None else shim)
    if module is None:
        return
    finder = _StubPackages()
    before = set(sys.modules)
    sys.meta_path.insert(0, finder)
    try:
        text = importlib.import_module(module).parser().format_help()
    except Exception:  # noqa: BLE001  (the usual, slower route then answers)
        text = None
    finally:
        sys.meta_path.remove(finder)
        if text is None:
            for name in set(sys.modules) - before:
                if name == STUBBED or name.startswith(STUBBED + "."):
                    del sys.modules[name]
    if text is not None:
        sys.stdout.write(text)
        sys.stdout.flush()
        raise SystemExit(0)


answer_help()
