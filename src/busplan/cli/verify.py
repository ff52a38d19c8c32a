"""The ``busplan verify`` command: judge a plan file in the Cartesian frame."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from busplan.cli.common import ScenarioArg, VehicleOption, load_for, nonempty_path, user_errors


def register(app: typer.Typer) -> None:
    """Add the ``verify`` command to ``app``."""
    app.command("verify")(verify_command)


def verify_command(
    scenario: ScenarioArg,
    plan_file: Annotated[
        Path, typer.Argument(metavar="PLAN.json", readable=False, help="plan file", parser=nonempty_path)
    ],
    binary: Annotated[
        bool, typer.Option("--sweepable-is-obstacle", help="judge with sweepable space counted as obstacle")
    ] = False,
    vehicle: VehicleOption = None,
) -> None:
    """Judge a plan file in the Cartesian frame. Exit 0 safe, 1 unsafe, 2 invalid input."""
    from busplan.core.errors import InputFileError
    from busplan.core.vehicle import ArticulatedBus
    from busplan.io.plan_file import read_plan_path, read_plan_stop
    from busplan.judge.verify import verify

    with user_errors():
        sc = load_for(scenario, vehicle)
        x, y, heading, phi = read_plan_path(plan_file)
        articulated = isinstance(sc.bus, ArticulatedBus)
        if articulated != (phi is not None):
            raise InputFileError(
                f"{plan_file}: path.articulation_angle: "
                + (
                    "missing: the scenario's bus is articulated"
                    if articulated
                    else "given, but the scenario's bus is rigid"
                )
            )
        stop = read_plan_stop(plan_file)
        if sc.stop is not None and stop is None:
            raise InputFileError(f"{plan_file}: stop.index: missing: the scenario has a [stop]")
        if sc.stop is None:
            stop = None  # a plan of the scenario with its stop, judged without it
        verdict = verify(sc, x, y, heading, articulation=phi, stop_index=stop, sweepable_is_obstacle=binary)
    typer.echo(f"{sc.name}: {'safe' if verdict.safe else 'UNSAFE'}")
    for key, value in verdict.to_dict().items():
        if key != "safe":
            typer.echo(f"  {key} {value}")
    if verdict.stop is not None:
        m = verdict.stop
        gaps = ", ".join(f"{g:.4f}" for g in m.gaps)
        typer.echo(
            f"  stop at pose {m.index}: door gaps {gaps} m, front door {m.position_error:+.4f} m along the "
            f"kerb, heading {m.heading_error:+.5f} rad ({'within' if m.within else 'outside'} tolerance)"
        )
    for problem in verdict.problems:
        typer.echo(f"  problem: {problem}")
    if not verdict.safe:
        raise typer.Exit(1)
