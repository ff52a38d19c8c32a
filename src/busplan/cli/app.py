"""The ``busplan`` command: the typer app, its commands and the console entry point.

Every command lives in a module of its own in :mod:`busplan.cli` and is added here by its
``register``; the commands share :mod:`busplan.cli.common` and never import this module. Exit status:
0 success, 2 for any user error (invalid input, unwritable output, bad usage), with
``error: <message>`` on stderr and no traceback; ``plan``, ``verify``, ``witness`` and ``fuzz`` use 1 for
their negative answers (no safe path, unsafe, no witness, violated invariants).
"""

from __future__ import annotations

import os
import sys

import typer

from busplan.cli import (
    bench,
    check,
    drive,
    fuzz,
    maps,
    plan,
    report,
    reproduce,
    show,
    stop_length,
    survey,
    trace,
    verify,
    warm_up,
    witness,
)
from busplan.cli.common import EXIT_USER_ERROR, is_validation_error
from busplan.core.errors import BusplanError

app = typer.Typer(
    name="busplan",
    help="Plan paths for 12 m city buses in tight urban streets (Oliveira et al., ITSC 2019).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,  # help texts are literal: "[m]" is a unit, not markup
)


@app.callback()
def _root() -> None:
    """Plan paths for 12 m city buses in tight urban streets (Oliveira et al., ITSC 2019)."""


for _command in (
    check,
    show,
    plan,
    report,
    verify,
    witness,
    stop_length,
    warm_up,
    reproduce,
    bench,
    fuzz,
    drive,
    maps,
    trace,
    survey,
):
    _command.register(app)


def main() -> None:
    """Console entry point: run :data:`app`; any user error left → ``error: ...`` and exit 2.

    The process then ends without the interpreter's teardown of every loaded module (after numba's
    kernels have been loaded that teardown takes longer than a small command): output is flushed and
    every file a command writes is closed when its function returns."""
    code = run()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


def run() -> int:
    """Run :data:`app` in this process and return the exit status (what :func:`main` exits with)."""
    try:
        app(prog_name="busplan")
    except SystemExit as exc:
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else _report(exc.code))
    except (BusplanError, OSError) as exc:
        return _report(exc)
    except Exception as exc:
        if not is_validation_error(exc):
            raise
        return _report(exc)
    return 0


def _report(problem: object) -> int:
    """Print ``error: problem`` to stderr; the user-error exit status."""
    print(f"error: {problem}", file=sys.stderr)
    return EXIT_USER_ERROR


if __name__ == "__main__":
    main()
