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

__all__ = ["DEBUG_ENV", "CommandError", "MissingInputError", "UserInputError", "is_user_error", "run_tool",
           "take_debug_flag"]

DEBUG_ENV = "HYP2FORMER_DEBUG"


class UserInputError(Exception):
    """Marker base of every bad-input error (mixed into the concrete error classes)."""


class MissingInputError(UserInputError, FileNotFoundError):
    """A file or folder given on the command line does not exist (the message names it)."""


class CommandError(SystemExit):
    """A command stops on bad input it found itself (a split it must refuse, a model it cannot use):
    :func:`run_tool` prints its message as one ``error:`` line and lets it end the process with
    status 2; code calling a command's ``main`` directly catches it as a ``SystemExit``."""

    def __init__(self, message: str) -> None:
        super().__init__(message)
        self.code = 2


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


def take_debug_flag(argv: list[str] | None = None) -> bool:
    """Whether a traceback is wanted: ``--debug`` in ``argv`` (default ``sys.argv``; removed from it,
    so that the tool's own parser never sees it) or ``HYP2FORMER_DEBUG`` set and not ``0``."""
    argv = sys.argv if argv is None else argv
    flag = "--debug" in argv
    while "--debug" in argv:
        argv.remove("--debug")
    return flag or os.environ.get(DEBUG_ENV, "") not in ("", "0")


def run_tool(main: Callable[..., object], *args, debug: bool | None = None) -> int:
    """``main(*args)`` with bad-input errors shown as one ``error:`` line (exit status 2).

    ``debug`` (default: :func:`take_debug_flag`) lets the exception through with its traceback.
    Returns ``main``'s exit status (0 when it returns something else)."""
    if debug is None:
        debug = take_debug_flag()
    try:
        result = main(*args)
    except CommandError as e:
        print(f"error: {e}", file=sys.stderr)
        raise
    except Exception as e:  # noqa: BLE001  (re-raised unless it is the user's input)
        if debug or not is_user_error(e):
            raise
        err = _user_error(e)
        text = str(err.args[0]) if isinstance(err, KeyError) and err.args else str(err)
        if "\nOriginal Traceback" in text:  # re-raised by a data-loader worker: its message is the last line
            last = text.rstrip().splitlines()[-1]
            text = last.split(": ", 1)[1] if last.startswith(f"{type(err).__name__}: ") else last
        first, _, rest = text.partition("\n")
        print(f"error: {first} (traceback: --debug or {DEBUG_ENV}=1)" + (f"\n{rest}" if rest else ""),
              file=sys.stderr)
        return 2
    return result if isinstance(result, int) else 0
