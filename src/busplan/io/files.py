"""Writing output files safely: atomically (temporary file in the target directory, then rename),
never over an input, with clear errors for missing or unwritable directories."""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

from busplan.core.errors import InputFileError
from busplan.core.input_files import parse_json, regular_file


def check_writable(path: str | os.PathLike[str]) -> Path:
    """The directory of output ``path``, after checking it exists and is writable and that ``path``
    is not a directory (:class:`InputFileError` otherwise). Returns the directory."""
    out = Path(path)
    directory = out.parent
    if not directory.is_dir():
        raise InputFileError(f"{out}: the output directory {str(directory)!r} does not exist")
    if out.is_dir():
        raise InputFileError(f"{out}: is a directory")
    if not os.access(directory, os.W_OK):
        raise InputFileError(f"{out}: the output directory {str(directory)!r} is not writable")
    return directory


def atomic_write(path: str | os.PathLike[str], write: Callable[[IO[bytes]], object]) -> Path:
    """Call ``write(fh)`` on a temporary file next to ``path``, then rename it over ``path``.

    An interrupted run leaves either the old file or the new one, never half a file. Raises
    :class:`InputFileError` if the directory is missing or not writable, or ``path`` is a directory.
    """
    out = Path(path)
    directory = check_writable(out)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{out.name}.", suffix=".tmp", dir=directory)
    except OSError as exc:
        raise InputFileError(f"{out}: cannot write into {str(directory)!r}: {exc.strerror or exc}") from None
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
        # mkstemp creates the file private (0600): keep the old file's mode, or what open() would
        # give a new file (0666 less the umask)
        os.chmod(tmp, out.stat().st_mode & 0o777 if out.exists() else 0o666 & ~_umask())
        os.replace(tmp, out)
    except OSError as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise InputFileError(f"{out}: cannot write: {exc.strerror or exc}") from None
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    return out


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_json(path: str | os.PathLike[str], data: Any) -> Path:
    """Write ``data`` as indented JSON, atomically; NaN or inf anywhere is refused (ValueError)."""
    encoded = (json.dumps(data, indent=1, allow_nan=False) + "\n").encode("utf-8")
    return atomic_write(path, lambda fh: fh.write(encoded))


def read_json(
    path: str | os.PathLike[str],
    *,
    constants: bool = False,
    object_pairs_hook: Callable[[list[tuple[str, Any]]], Any] | None = None,
) -> Any:
    """Read a JSON file, with :class:`InputFileError` for missing, unreadable, not regular (a FIFO, a
    device) or invalid files (bad syntax, NaN, an integer too large for a float, nesting too deep);
    with ``constants`` NaN and Infinity are read as floats, for a reader that names their field;
    ``object_pairs_hook`` builds the objects (json.loads's)."""
    p = regular_file(path)
    try:
        text = p.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise InputFileError(f"{p}: not UTF-8 text") from None
    except OSError as exc:
        raise InputFileError(f"{p}: cannot read: {exc.strerror or exc}") from None
    try:
        return parse_json(text, object_pairs_hook, constants=constants)
    except json.JSONDecodeError as exc:
        raise InputFileError(
            f"{p}: invalid JSON at line {exc.lineno}, column {exc.colno}: {exc.msg}"
        ) from None
    except ValueError as exc:
        raise InputFileError(f"{p}: {exc}") from None
