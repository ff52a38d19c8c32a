"""The ``busplan report`` command: a plan's swept-path report, one self-contained HTML file."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from busplan.cli.common import (
    ScenarioArg,
    VehicleOption,
    check_report_path,
    load_for,
    nonempty_path,
    output_file,
    user_errors,
)


def register(app: typer.Typer) -> None:
    """Add the ``report`` command to ``app``."""
    app.command("report")(report_command)


def report_command(
    scenario: ScenarioArg,
    plan_file: Annotated[
        Path,
        typer.Argument(
            metavar="PLAN.json", readable=False, help="plan file (busplan plan -o)", parser=nonempty_path
        ),
    ],
    output: Annotated[
        Path,
        typer.Option("-o", "--output", metavar="REPORT.html", help="report to write", parser=output_file),
    ],
    vehicle: VehicleOption = None,
) -> None:
    """Write a plan's swept-path report: one HTML file that works offline (docs/report.md).

    Exit 0 written, 2 invalid input (the scenario, the plan file, the output path)."""
    from busplan.io.plan_file import read_plan
    from busplan.viz.report import write_report

    with user_errors():
        check_report_path(output, scenario, plan_file)
        sc = load_for(scenario, vehicle)
        write_report(output, sc, read_plan(plan_file))  # checked: the file, the field, the problem
    typer.echo(f"wrote {output}")
