"""The ``busplan stop-length`` command: the shortest clear kerb of a stop between parked vehicles."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from busplan.cli.common import ScenarioArg, VehicleOption, load_for, nonempty_path, user_errors


def register(app: typer.Typer) -> None:
    """Add the ``stop-length`` command to ``app``."""
    app.command("stop-length")(stop_length_command)


def stop_length_command(
    scenario: ScenarioArg,
    out: Annotated[
        Path,
        typer.Option(
            "--out", metavar="DIR", help="directory for stop-length.json and .png", parser=nonempty_path
        ),
    ],
    vehicle: VehicleOption = None,
) -> None:
    """The shortest clear kerb of a stop between two parked vehicles (bisection to 0.1 m).

    The bus must dock within the stop's tolerances and depart without touching either vehicle or
    the platform. Writes DIR/stop-length.json and DIR/stop-length.png (the approach and departure's swept
    path). Exit 0 found, 1 no length found, 2 invalid input."""
    from busplan.core.errors import InputFileError
    from busplan.io.files import write_json
    from busplan.tools.stop_length import stop_length
    from busplan.viz.plan_figure import figure_plan
    from busplan.viz.plotting import save_figure

    with user_errors():
        if out.exists() and not out.is_dir():
            raise InputFileError(f"{out}: exists and is not a directory; --out needs a directory")
        sc = load_for(scenario, vehicle)
        result = stop_length(sc)
        out.mkdir(parents=True, exist_ok=True)  # after the search: a refused scenario leaves no folder
        write_json(out / "stop-length.json", result.to_dict())
        save_figure(figure_plan(result.scenario, result.plan, every=2.0), out / "stop-length.png")
    stop = result.plan.verdict.stop if result.plan.verdict is not None else None
    gaps = ", ".join(f"{g:.3f}" for g in stop.gaps) if stop is not None else "–"
    typer.echo(
        f"{sc.name} ({sc.bus.name}): clear kerb {result.clear_length:.1f} m ({result.behind:.1f} m behind "
        f"the marker, {result.ahead:.1f} m ahead); {result.plan.status.value}, door gaps {gaps} m"
    )
    typer.echo(f"  wrote {out / 'stop-length.json'} and {out / 'stop-length.png'}")
    if not result.plan.solved:
        raise typer.Exit(1)
