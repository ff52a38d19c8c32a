"""The ``busplan warm-up`` command: compile or load the planner's kernels."""

from __future__ import annotations

import typer


def register(app: typer.Typer) -> None:
    """Add the ``warm-up`` command to ``app``."""
    app.command("warm-up")(warm_up_command)


def warm_up_command() -> None:
    """Compile the planner's kernels once (after an install or a change of busplan), or load them
    if they are compiled already, and say how long it took; set-up runs it so no plan pays for it."""
    from busplan.planning.planner import warm_up

    report = warm_up()
    what = "compiled" if report.compiled else "loaded (already compiled)"
    where = f"; cached in {report.cache_dir}" if report.cache_dir else ""
    typer.echo(
        f"warm-up: {report.versions} kernel versions of the planner {what} in {report.seconds:.1f} s{where}"
    )
