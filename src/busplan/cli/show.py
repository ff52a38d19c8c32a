"""The ``busplan show`` command: draw a scenario."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from busplan.cli.common import ScenarioArg, check_figure_path, output_file, user_errors


def register(app: typer.Typer) -> None:
    """Add the ``show`` command to ``app``."""
    app.command("show")(show)


def show(
    scenario: ScenarioArg,
    output: Annotated[
        Path,
        typer.Option(
            "-o",
            "--output",
            metavar="FIG",
            readable=False,
            help="figure to write (.png, .svg or .pdf)",
            parser=output_file,
        ),
    ],
) -> None:
    """Draw a scenario: Cartesian view and road-aligned view, with the bus at its start pose."""
    from busplan.viz.plotting import figure_scenario, save_figure  # matplotlib only when drawing
    from busplan.world.scenario import load_scenario

    with user_errors():
        check_figure_path(output, scenario)
        sc = load_scenario(scenario)
        written = save_figure(figure_scenario(sc), output)
    typer.echo(f"wrote {written}")
