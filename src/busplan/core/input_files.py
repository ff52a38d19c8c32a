"""Reading the user's input files: only regular files, and JSON whose numbers and nesting a program
can hold.

A path that names a FIFO, a character device or a socket would block a reader or feed it without
end (``/dev/zero``), so every reader of a scenario, plan, trace or map asks :func:`regular_file`
first. :func:`parse_json` refuses what Python's own parser takes but the planner cannot use: the
constants NaN and Infinity, integers too large for a float, and nesting deep enough to exhaust the
interpreter's recursion limit.
"""

from __future__ import annotations

import json
import os
import stat
from collections.abc import Callable
from pathlib import Path
from typing import Any

from busplan.core.errors import InputFileError

#: Digits of the longest integer literal :func:`parse_json` accepts (float's range ends near 1.8e308).
MAX_INTEGER_DIGITS = 300


def regular_file(path: str | os.PathLike[str], what: str = "file", name: str | None = None) -> Path:
    """``path`` as a Path, after checking it names a regular file (links followed).

    Raises :class:`InputFileError` (``name: what is wrong``, name defaulting to the path) when it
    does not exist, is a directory, or is a FIFO, device or socket; ``what`` names the kind of file
    expected in the directory message (e.g. "a scenario file")."""
    p = Path(path)
    label = str(path) if name is None else name
    try:
        mode = p.stat().st_mode
    except FileNotFoundError:
        raise InputFileError(f"{label}: no such file") from None
    except PermissionError:
        raise InputFileError(f"{label}: permission denied (cannot read the file)") from None
    except OSError as exc:
        raise InputFileError(f"{label}: cannot read the file: {exc.strerror or exc}") from None
    if stat.S_ISDIR(mode):
        raise InputFileError(f"{label}: is a directory, not {what}")
    if not stat.S_ISREG(mode):
        kind = (
            "a FIFO"
            if stat.S_ISFIFO(mode)
            else "a device"
            if stat.S_ISCHR(mode) or stat.S_ISBLK(mode)
            else "a socket"
        )
        raise InputFileError(f"{label}: is {kind}, not a regular file; give {what} on disk")
    return p


def parse_json(
    text: str,
    object_pairs_hook: Callable[[list[tuple[str, Any]]], Any] | None = None,
    *,
    constants: bool = False,
) -> Any:
    """``json.loads(text)`` that raises ValueError (message without a file name) for NaN, Infinity
    (unless ``constants``: then they are read as floats, for a schema that names their field), an
    integer of more than :data:`MAX_INTEGER_DIGITS` digits, or nesting deeper than the interpreter
    can parse; json.JSONDecodeError (a ValueError) for bad syntax as usual."""
    try:
        return json.loads(
            text,
            parse_constant=None if constants else _reject_constant,
            parse_int=_bounded_int,
            object_pairs_hook=object_pairs_hook,
        )
    except RecursionError:
        raise ValueError("arrays or objects nested too deeply to read") from None


def _reject_constant(name: str) -> Any:
    """parse_constant of :func:`parse_json`: NaN, Infinity and -Infinity are refused."""
    raise ValueError(f"non-finite number {name} is not allowed")


def _bounded_int(literal: str) -> int:
    """parse_int of :func:`parse_json`: the integer, if it has at most MAX_INTEGER_DIGITS digits."""
    digits = len(literal.lstrip("-"))
    if digits > MAX_INTEGER_DIGITS:
        raise ValueError(f"an integer of {digits} digits is out of range (at most {MAX_INTEGER_DIGITS})")
    return int(literal)
