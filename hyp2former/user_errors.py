"""Errors in a user's data or settings, and how the command-line tools show them.

Every exception the project raises for bad input (a missing dataset, a malformed hierarchy or
description file, an unregistered dataset name, a config value out of range, a panoptic PNG of
the wrong size, ...) is a :class:`UserInputError` as well as its usual type (``ValueError``,
``FileNotFoundError``, ...). Its message names the file and the fix. The tools run their
``main`` through :func:`run_tool`: such an error prints as ``error: <message>`` without a
traceback and exits with status 2; ``--debug`` or ``HYP2FORMER_DEBUG=1`` shows the traceback.
Any other exception (a programming error) keeps its traceback.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable

__all__ = ["DEBUG_ENV", "UserInputError", "is_user_error", "run_tool"]

DEBUG_ENV = "HYP2FORMER_DEBUG"


class UserInputError(Exception):
    """Marker base of every bad-input error (mixed into the concrete error classes)."""


def is_user_error(exc: BaseException) -> bool:
    """``exc`` or an exception it was raised from is a :class:`UserInputError`."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, UserInputError):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False


def _user_error(exc: BaseException) -> BaseException:
    while not isinstance(exc, UserInputError):
        exc = exc.__cause__ or exc.__context__
    return exc


def run_tool(main: Callable[..., object], *args, argv: list[str] | None = None) -> int:
    """``main(*args)`` with bad-input errors shown as one ``error:`` line (exit status 2).

    ``--debug`` in ``argv`` (default ``sys.argv``; it is removed there) or ``HYP2FORMER_DEBUG=1``
    lets the exception through with its traceback."""
    argv = sys.argv if argv is None else argv
    debug = os.environ.get(DEBUG_ENV, "") not in ("", "0")
    if "--debug" in argv:
        argv.remove("--debug")
        debug = True
    try:
        result = main(*args)
    except Exception as e:  # noqa: BLE001  (re-raised unless it is the user's input)
        if debug or not is_user_error(e):
            raise
        err = _user_error(e)
        text = str(err.args[0]) if isinstance(err, KeyError) and err.args else str(err)
        first, _, rest = text.partition("\n")
        print(f"error: {first} (traceback: --debug or {DEBUG_ENV}=1)" + (f"\n{rest}" if rest else ""),
              file=sys.stderr)
        return 2
    return result if isinstance(result, int) else 0
