"""The ``busplan check`` command: validate a scenario file and print its summary."""

from __future__ import annotations

import typer

from busplan.cli.common import ScenarioArg, describe_scenario, user_errors


def register(app: typer.Typer) -> None:
    """Add the ``check`` command to ``app``."""
    app.command("check")(check)


def check(scenario: ScenarioArg) -> None:
    """Validate a scenario file and print a summary; exit 2 if it is invalid."""
    from busplan.world.scenario import load_scenario

    with user_errors():
        sc = load_scenario(scenario)
    typer.echo(describe_scenario(sc))
    typer.echo("ok: the scenario is valid")
