"""The one shape of every user command.

A command is a library module with ``parser()`` (an :func:`command_parser`), ``run(args) -> int``
and ``main(argv: list[str] | None = None) -> int`` = :func:`run_command`; where the docs call it
by a path (``tools/<name>.py``, ``datasets/<name>.py``), that file is a shim of a few lines that
calls ``main``. Every command therefore has:

* the same ``--help`` layout: ``usage``, the module docstring's first line, the options, then
  the rest of the docstring (the synopsis and what it writes) as it is written;
* the same error convention: bad input (a :class:`~.user_errors.UserInputError`) is one
  ``error:`` line on stderr and exit status 2, ``--debug`` (or ``HYP2FORMER_DEBUG=1``) shows
  the traceback instead; an argument the parser rejects is argparse's usage line and status 2;
* the same thread policy: OpenMP threads sleep while they wait unless the user set
  ``OMP_WAIT_POLICY`` (:func:`thread_policy`, before torch loads), and nothing sets a thread
  count unless a ``--threads N`` option asks.
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Callable, Sequence

from .user_errors import DEBUG_ENV, run_tool, take_debug_flag

__all__ = ["HELP_FLAGS", "command_parser", "help_wanted", "run_command", "thread_policy"]

HELP_FLAGS = ("-h", "--help")
STOP = ("--opts", "--")  # what follows is not the command's own options


def help_wanted(argv: list[str]) -> bool:
    """``-h`` / ``--help`` among the command's own options (not after ``--opts`` or ``--``)."""
    for a in argv:
        if a in STOP:
            return False
        if a in HELP_FLAGS:
            return True
    return False


def thread_policy() -> None:
    """``OMP_WAIT_POLICY=PASSIVE`` unless set (libgomp reads it when torch loads): measured in
    docs/BENCHMARKS.md, "Threads on a shared CPU"."""
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")


def command_parser(prog: str, doc: str, parents: Sequence[argparse.ArgumentParser] = ()) -> argparse.ArgumentParser:
    """The parser of a command called as ``prog``, described by its module docstring ``doc``
    (``parents``: parsers whose arguments it takes over, e.g. detectron2's
    ``default_argument_parser()``)."""
    first, _, rest = (doc or "").strip().partition("\n")
    ap = argparse.ArgumentParser(prog=prog, description=first.strip(), epilog=rest.strip() or None,
                                 formatter_class=argparse.RawDescriptionHelpFormatter, parents=list(parents),
                                 conflict_handler="resolve")
    ap.add_argument("--debug", action="store_true",
                    help=f"show the traceback of a bad-input error instead of one line (also {DEBUG_ENV}=1)")
    return ap


def run_command(parser: argparse.ArgumentParser, run: Callable[[argparse.Namespace], int | None],
                argv: list[str] | None = None) -> int:
    """Parse ``argv`` (default: the command line) and ``run`` it under the error convention;
    returns the exit status."""
    import sys

    argv = list(sys.argv[1:] if argv is None else argv)
    debug = take_debug_flag(argv)
    args = parser.parse_args(argv)
    args.debug = debug
    return run_tool(run, args, debug=debug)
