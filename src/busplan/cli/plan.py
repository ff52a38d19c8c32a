"""The ``busplan plan`` command: plan a path."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from busplan.cli.common import (
    ScenarioArg,
    VehicleOption,
    check_bag_path,
    check_figure_path,
    check_output_path,
    check_report_path,
    load_for,
    output_file,
    parse_overrides,
    resolved_path,
    user_errors,
)

if TYPE_CHECKING:
    from busplan.planning.plan import Plan
    from busplan.world.scenario import Scenario


def register(app: typer.Typer) -> None:
    """Add the ``plan`` command to ``app``."""
    app.command("plan")(plan)


def plan(
    scenario: ScenarioArg,
    output: Annotated[
        Path | None,
        typer.Option("-o", "--output", metavar="PLAN.json", help="plan file to write", parser=output_file),
    ] = None,
    plot: Annotated[
        Path | None,
        typer.Option(
            "--plot", metavar="FIG", help="figure to write (.png, .svg or .pdf)", parser=output_file
        ),
    ] = None,
    settings: Annotated[
        list[str] | None,
        typer.Option("--set", metavar="KEY=VALUE", help="override a planner setting (repeatable)"),
    ] = None,
    vehicle: VehicleOption = None,
    report: Annotated[
        Path | None,
        typer.Option(
            "--report",
            metavar="REPORT.html",
            help="swept-path report to write (one HTML file)",
            parser=output_file,
        ),
    ] = None,
    bag: Annotated[
        Path | None,
        typer.Option(
            "--bag",
            metavar="OUT.mcap",
            help="ROS 2 bag to write: the path (nav_msgs/Path) and the body envelope (MarkerArray)",
            parser=output_file,
        ),
    ] = None,
) -> None:
    """Plan a path. Exit 0 solved, 1 no safe path (the plan file is still written), 2 invalid input."""
    import shlex
    import sys

    from busplan.planning.planner import plan as run_plan
    from busplan.planning.planner import resolve_settings
    from busplan.planning.session import planning_session

    outputs = _Outputs(output, plot, report, bag)
    with user_errors():
        outputs.check(scenario)
        sc = load_for(scenario, vehicle)
        trace = sc.reference_info.trace if sc.reference_info is not None else None
        if trace is not None:  # the reference's own file (a bag folder: every file in it) is an input too
            read = Path(trace.path)
            outputs.check(scenario, read, *(sorted(read.iterdir()) if read.is_dir() else []))
        cfg = resolve_settings(sc, None).with_overrides(parse_overrides(settings), source="--set")
        with planning_session():
            result = run_plan(sc, cfg)
        data = result.to_dict()
        data["command"] = "busplan plan " + " ".join(shlex.quote(a) for a in sys.argv[2:])
        if sc.reference_info is not None and (sc.reference_info.trace or sc.reference_info.smoothing):
            data["reference"] = sc.reference_info.to_dict()
        outputs.write(sc, result, data, cfg.sweepable_is_obstacle)
    _echo(sc, result)
    for out in outputs.paths():
        typer.echo(f"  wrote {out}")
    if not result.solved:
        raise typer.Exit(1)


@dataclass(frozen=True)
class _Outputs:
    """The files ``plan`` writes (None: not asked for)."""

    output: Path | None
    plot: Path | None
    report: Path | None
    bag: Path | None

    def paths(self) -> list[Path]:
        return [p for p in (self.output, self.plot, self.report, self.bag) if p is not None]

    def check(self, *inputs: Path) -> None:
        """Refuse outputs that are inputs, of the wrong type or one file twice, before any work."""
        from busplan.core.errors import InputFileError

        seen: dict[Path, Path] = {}
        for given in self.paths():
            if seen.setdefault(resolved_path(given), given) is not given:
                raise InputFileError(f"{given}: named for two outputs; give each output its own file")
        for path, check in (
            (self.output, check_output_path),
            (self.plot, check_figure_path),
            (self.report, check_report_path),
            (self.bag, check_bag_path),
        ):
            if path is not None:
                check(path, *inputs)

    def write(self, sc: Scenario, result: Plan, data: dict[str, Any], sweepable_is_obstacle: bool) -> None:
        from busplan.io.files import write_json

        if self.output is not None:
            write_json(self.output, data)
        if self.report is not None:
            from busplan.viz.report import write_report

            write_report(self.report, sc, data)
        if self.bag is not None:
            from busplan.io.plan_bag import write_plan_bag

            write_plan_bag(self.bag, sc, data)
        if self.plot is not None:
            from busplan.viz.plan_figure import figure_plan
            from busplan.viz.plotting import save_figure

            save_figure(figure_plan(sc, result, sweepable_is_obstacle=sweepable_is_obstacle), self.plot)


def _echo(sc: Scenario, result: Plan) -> None:
    """The outcome lines on standard output: the status, the judge's figures, the reference, the timing."""
    from busplan.judge.verify import report_text

    v = result.verdict
    typer.echo(f"{sc.name}: {result.status.value}: {result.message}")
    if v is not None:
        typer.echo(
            f"  penetration {v.penetration:.3f} m, clearance {v.min_clearance:.3f} m, wheel exit "
            f"{v.wheel_exit:.3f} m, {report_text(v)}"
        )
    if sc.reference_info is not None and (summary := sc.reference_info.summary()):
        typer.echo(f"  reference {summary}")
    for d in result.diagnosis[1:]:
        typer.echo(f"  also: {d.text}")
    t = result.timing
    typer.echo(
        f"  {len(result.iterations)} SQP iterations, {1e3 * t.total_s:.1f} ms (geometry "
        f"{1e3 * t.geometry_s:.1f}, assembly {1e3 * t.assembly_s:.1f}, QP {1e3 * t.solve_s:.1f})"
    )
