"""The ``busplan`` command.

One function per command; the helpers (:func:`fail`, :func:`user_errors`, :func:`describe_scenario`,
:func:`check_output_path`) are shared. Exit status: 0 success, 2 for any user error (invalid input,
unwritable output, bad usage), with ``error: <message>`` on stderr and no traceback.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, NoReturn

import typer

from busplan.errors import BusplanError, InputFileError, SettingsError
from busplan.files import check_writable

if TYPE_CHECKING:
    from busplan.scenario import Scenario

# The commands import numpy, the planner and the rest of the domain when they run, not here:
# `busplan --help` and the argument parsing then start without loading them.

#: Exit status of user errors (the same as typer's usage errors).
EXIT_USER_ERROR = 2

app = typer.Typer(
    name="busplan",
    help="Plan paths for 12 m city buses in tight urban streets (Oliveira et al., ITSC 2019).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


@app.callback()
def _root() -> None:
    """Plan paths for 12 m city buses in tight urban streets (Oliveira et al., ITSC 2019)."""


# ---------------------------------------------------------------------- shared helpers
def fail(message: str) -> NoReturn:
    """Print ``error: message`` to stderr and exit with status 2."""
    typer.echo(f"error: {message}", err=True)
    raise typer.Exit(EXIT_USER_ERROR)


@contextmanager
def user_errors() -> Iterator[None]:
    """Turn busplan errors (and stray OS / validation errors) inside the block into :func:`fail`."""
    try:
        yield
    except BusplanError as exc:
        fail(str(exc))
    except OSError as exc:
        fail(f"{exc.filename}: {exc.strerror}" if exc.filename and exc.strerror else str(exc))
    except Exception as exc:
        if not _is_validation_error(exc):
            raise
        fail(str(exc))


def _is_validation_error(exc: BaseException) -> bool:
    """Whether ``exc`` is pydantic's ValidationError (pydantic is not imported to find out: an error
    raised before it was loaded cannot be one)."""
    pydantic = sys.modules.get("pydantic")
    return pydantic is not None and isinstance(exc, pydantic.ValidationError)


def check_output_path(output: Path, *inputs: Path) -> None:
    """Refuse an output path that is one of the input files (never overwrite an input)."""
    target = output.resolve()
    for src in inputs:
        same = target == src.resolve()
        if not same and output.exists() and src.exists():
            same = os.path.samefile(output, src)
        if same:
            raise InputFileError(f"{output}: this is the input file {src}; refusing to overwrite it")
    check_writable(output)


def check_figure_path(output: Path, *inputs: Path) -> None:
    """:func:`check_output_path`, and the figure type must be one busplan writes."""
    from busplan.plotting import FORMATS

    check_output_path(output, *inputs)
    if output.suffix.lower().lstrip(".") not in FORMATS:
        raise InputFileError(
            f"{output}: unsupported figure type {output.suffix or '(none)'!r}; use one of "
            + ", ".join(f".{f}" for f in FORMATS)
        )


def describe_scenario(sc: Scenario) -> str:
    """A short, human-readable summary of a scenario (several lines)."""
    import numpy as np
    import shapely

    from busplan.scenario import Label

    path, bus, st = sc.reference, sc.bus, sc.start
    s = np.linspace(0.0, path.length, max(int(np.ceil(path.length / 0.05)), 2) + 1)
    kappa = path.curvature(s)
    j = int(np.argmax(np.abs(kappa)))
    k_max = float(abs(kappa[j]))
    radius = f", radius {1 / k_max:.1f} m" if k_max > 1e-9 else ""
    per_label = []
    for label in Label:
        polys = [r.polygon for r in sc.regions if r.label == label]
        if polys:
            area = float(shapely.union_all(polys).area)
            per_label.append(f"{label.value} {len(polys)} ({area:.1f} m²)")
    x, y, heading = (round(v, 4) + 0.0 for v in sc.start_pose())  # + 0.0: no "-0.0000"
    planner = ", ".join(f"{k} = {v!r}" for k, v in sc.planner.items()) or "(defaults)"
    lines = [
        f"scenario   {sc.name}" + (f"  [{sc.source}]" if sc.source else ""),
        *([f"           {sc.description}"] if sc.description else []),
        f"reference  length {path.length:.2f} m, {len(path.waypoints)} waypoints; "
        f"max |curvature| {k_max:.4f} 1/m{radius} at s = {s[j]:.2f} m",
        f"regions    {len(sc.regions)}: " + ", ".join(per_label) + "  (area of each label's union)",
        f"bus        {bus.name}: length {bus.length:.2f} m, width {bus.width:.2f} m, wheelbase "
        f"{bus.wheelbase:.2f} m, overhangs {bus.front_overhang:.2f} m front / "
        f"{bus.rear_overhang:.2f} m rear; "
        f"max curvature {bus.max_curvature:g} 1/m, max curvature rate {bus.max_curvature_rate:g} 1/m²",
        f"start      e_y {st.lateral_offset:.3f} m, e_psi {st.heading_error:.4f} rad, curvature "
        f"{st.curvature:.4f} 1/m; rear axle at ({x:.2f}, {y:.2f}) m, heading {heading:.4f} rad",
        f"planner    {planner}",
    ]
    return "\n".join(lines)


ScenarioArg = Annotated[
    Path, typer.Argument(metavar="SCENARIO", readable=False, help="scenario file (.toml or .json)")
]


# ---------------------------------------------------------------------- commands
@app.command()
def check(scenario: ScenarioArg) -> None:
    """Validate a scenario file and print a summary; exit 2 if it is invalid."""
    from busplan.scenario import load_scenario

    with user_errors():
        sc = load_scenario(scenario)
    typer.echo(describe_scenario(sc))
    typer.echo("ok: the scenario is valid")


@app.command()
def show(
    scenario: ScenarioArg,
    output: Annotated[
        Path,
        typer.Option(
            "-o", "--output", metavar="FIG", readable=False, help="figure to write (.png, .svg or .pdf)"
        ),
    ],
) -> None:
    """Draw a scenario: Cartesian view and road-aligned view, with the bus at its start pose."""
    from busplan.plotting import figure_scenario, save_figure  # matplotlib only when drawing
    from busplan.scenario import load_scenario

    with user_errors():
        check_figure_path(output, scenario)
        sc = load_scenario(scenario)
        written = save_figure(figure_scenario(sc), output)
    typer.echo(f"wrote {written}")


@app.command()
def plan(
    scenario: ScenarioArg,
    output: Annotated[
        Path | None, typer.Option("-o", "--output", metavar="PLAN.json", help="plan file to write")
    ] = None,
    plot: Annotated[
        Path | None, typer.Option("--plot", metavar="FIG", help="figure to write (.png, .svg or .pdf)")
    ] = None,
    settings: Annotated[
        list[str] | None,
        typer.Option("--set", metavar="KEY=VALUE", help="override a planner setting (repeatable)"),
    ] = None,
) -> None:
    """Plan a path. Exit 0 solved, 1 no safe path (the plan file is still written), 2 invalid input."""
    from busplan.files import write_json
    from busplan.planner import plan as run_plan
    from busplan.planner import resolve_settings
    from busplan.scenario import load_scenario
    from busplan.verify import report_text

    with user_errors():
        if output is not None:
            check_output_path(output, scenario)
        if plot is not None:
            check_figure_path(plot, scenario)
        sc = load_scenario(scenario)
        overrides: dict[str, str] = {}
        for item in settings or []:
            key, sep, value = item.partition("=")
            if not sep or not key.strip():
                raise SettingsError(f"--set expects KEY=VALUE, got {item!r}")
            overrides[key.strip()] = value
        cfg = resolve_settings(sc, None).with_overrides(overrides, source="--set")
        result = run_plan(sc, cfg)
        if output is not None:
            write_json(output, result.to_dict())
        if plot is not None:
            from busplan.plan_figure import figure_plan
            from busplan.plotting import save_figure

            save_figure(figure_plan(sc, result, sweepable_is_obstacle=cfg.sweepable_is_obstacle), plot)
    v = result.verdict
    typer.echo(f"{sc.name}: {result.status.value}: {result.message}")
    if v is not None:
        typer.echo(
            f"  penetration {v.penetration:.3f} m, clearance {v.min_clearance:.3f} m, wheel exit "
            f"{v.wheel_exit:.3f} m, {report_text(v)}"
        )
    for d in result.diagnosis[1:]:
        typer.echo(f"  also: {d.text}")
    t = result.timing
    typer.echo(
        f"  {len(result.iterations)} SQP iterations, {1e3 * t.total_s:.1f} ms (geometry "
        f"{1e3 * t.geometry_s:.1f}, assembly {1e3 * t.assembly_s:.1f}, QP {1e3 * t.solve_s:.1f})"
    )
    for out in (output, plot):
        if out is not None:
            typer.echo(f"  wrote {out}")
    if not result.solved:
        raise typer.Exit(1)


@app.command("verify")
def verify_command(
    scenario: ScenarioArg,
    plan_file: Annotated[Path, typer.Argument(metavar="PLAN.json", readable=False, help="plan file")],
    binary: Annotated[
        bool, typer.Option("--sweepable-is-obstacle", help="judge with sweepable space counted as obstacle")
    ] = False,
) -> None:
    """Judge a plan file in the Cartesian frame. Exit 0 safe, 1 unsafe, 2 invalid input."""
    from busplan.plan_file import read_plan_poses
    from busplan.scenario import load_scenario
    from busplan.verify import verify

    with user_errors():
        sc = load_scenario(scenario)
        x, y, heading = read_plan_poses(plan_file)
        verdict = verify(sc, x, y, heading, sweepable_is_obstacle=binary)
    typer.echo(f"{sc.name}: {'safe' if verdict.safe else 'UNSAFE'}")
    for key, value in verdict.to_dict().items():
        if key != "safe":
            typer.echo(f"  {key} {value}")
    for problem in verdict.problems:
        typer.echo(f"  problem: {problem}")
    if not verdict.safe:
        raise typer.Exit(1)


@app.command("warm-up")
def warm_up_command() -> None:
    """Compile the planner's kernels once (after an install or a change of busplan), or load them
    if they are compiled already, and say how long it took; set-up runs it so no plan pays for it."""
    from busplan.planner import warm_up

    report = warm_up()
    what = "compiled" if report.compiled else "loaded (already compiled)"
    where = f"; cached in {report.cache_dir}" if report.cache_dir else ""
    typer.echo(
        f"warm-up: {report.versions} kernel versions of the planner {what} in {report.seconds:.1f} s{where}"
    )


def _register_commands() -> None:
    """Commands that live in their own modules (each imports the domain only when run)."""
    from busplan import cli_bench, cli_drive, cli_fuzz, cli_maps, cli_reproduce

    cli_reproduce.register(app)
    cli_bench.register(app)
    cli_fuzz.register(app)
    cli_drive.register(app)
    cli_maps.register(app)


_register_commands()


def main() -> None:
    """Console entry point: run :data:`app`; any user error left → ``error: ...`` and exit 2.

    The process then ends without the interpreter's teardown of every loaded module (after numba's
    kernels have been loaded that teardown takes longer than a small command): output is flushed and
    every file a command writes is closed when its function returns."""
    code = _run()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


def _run() -> int:
    """Run :data:`app` and return the exit status."""
    try:
        app(prog_name="busplan")
    except SystemExit as exc:
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else _report(exc.code))
    except (BusplanError, OSError) as exc:
        return _report(exc)
    except Exception as exc:
        if not _is_validation_error(exc):
            raise
        return _report(exc)
    return 0


def _report(problem: object) -> int:
    """Print ``error: problem`` to stderr; the user-error exit status."""
    print(f"error: {problem}", file=sys.stderr)
    return EXIT_USER_ERROR


if __name__ == "__main__":
    main()
