"""The ``busplan witness`` command: search a scenario for a safe path, independently of the SQP."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from busplan.cli.common import ScenarioArg, check_output_path, fail, output_file, user_errors


def register(app: typer.Typer) -> None:
    """Add the ``witness`` command to ``app``."""
    app.command("witness")(witness_command)


def witness_command(
    scenario: ScenarioArg,
    output: Annotated[
        Path | None,
        typer.Option(
            "-o",
            "--output",
            metavar="PATH.json",
            help="plan file of the witness to write",
            parser=output_file,
        ),
    ] = None,
    budget: Annotated[float, typer.Option("--budget", metavar="SECONDS", help="search time [s]")] = 30.0,
    binary: Annotated[
        bool, typer.Option("--sweepable-is-obstacle", help="search with sweepable space counted as obstacle")
    ] = False,
) -> None:
    """Search for a path the judge calls safe: a witness that a refusal was false.

    Exit 0 found, 1 none within the budget (the file is still written), 2 invalid input."""
    import math

    from busplan.io.files import write_json
    from busplan.judge.verify import report_text
    from busplan.tools.witness import find_witness
    from busplan.world.scenario import load_scenario

    with user_errors():
        if not (math.isfinite(budget) and budget > 0):
            fail(f"--budget: expected a positive number of seconds, got {budget}")
        if output is not None:
            check_output_path(output, scenario)
        sc = load_scenario(scenario)
        report = find_witness(sc, budget, sweepable_is_obstacle=binary)
        if output is not None:
            write_json(output, report.to_dict())
    typer.echo(f"{sc.name}: {'witness found' if report.found else 'no witness'}: {report.result.reason}")
    v = report.plan.verdict
    if v is not None:
        typer.echo(
            f"  penetration {v.penetration:.3f} m, clearance {v.min_clearance:.3f} m, wheel exit "
            f"{v.wheel_exit:.3f} m, {report_text(v)}"
        )
    if output is not None:
        typer.echo(f"  wrote {output}")
    if not report.found:
        raise typer.Exit(1)
