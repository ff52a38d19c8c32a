"""The ``busplan drive`` command: closed-loop driving with online replanning (docs/online.md).

``register(app)`` adds the command to the ``busplan`` typer app. Exit status: 0 the route was
completed and the driven path is judged safe, 1 the bus stopped, collided or the judge rejects the
driven path (the log and the animation are still written), 2 invalid input.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from busplan.cli.common import nonempty_path, output_file

if TYPE_CHECKING:
    from busplan.tools.simulate import DriveProgress, DriveResult

_SCENARIO = Annotated[
    Path,
    typer.Argument(
        metavar="SCENARIO", readable=False, help="scenario file (.toml or .json)", parser=nonempty_path
    ),
]
# The options of the command that take more than a line.
_LOG = Annotated[
    Path | None,
    typer.Option("-o", "--output", metavar="LOG.json", help="drive log to write", parser=output_file),
]
_ANIMATION = Annotated[
    Path | None,
    typer.Option("--animate", metavar="OUT.gif", help="animation to write (.gif)", parser=output_file),
]
_NOISE_CORRELATION = Annotated[
    float, typer.Option(help="correlation length of the noise (m), 0: independent samples")
]
_TRACKING_MARGIN = Annotated[
    float, typer.Option(help="room the plans leave for tracking and localisation errors (m)")
]
_SETTINGS = Annotated[
    list[str] | None,
    typer.Option("--set", metavar="KEY=VALUE", help="override a planner setting (repeatable)"),
]
#: Progress lines on stderr: one every this many metres of the route, and at every failed replan.
PROGRESS_EVERY = 10.0


def register(app: typer.Typer) -> None:
    """Add ``busplan drive`` to ``app``."""
    app.command("drive")(drive_command)


def drive_command(
    scenario: _SCENARIO,
    output: _LOG = None,
    animate: _ANIMATION = None,
    speed: Annotated[float, typer.Option(help="cruise speed (m/s)")] = 5.0,
    replan_every: Annotated[float, typer.Option(help="distance driven between replans (m)")] = 0.5,
    horizon: Annotated[float, typer.Option(help="planned length ahead of the rear axle (m)")] = 60.0,
    noise: Annotated[float, typer.Option(help="pose noise: std of the measured x and y (m)")] = 0.0,
    heading_noise: Annotated[float, typer.Option(help="std of the measured heading (rad)")] = 0.0,
    noise_correlation: _NOISE_CORRELATION = 0.0,
    tracking_margin: _TRACKING_MARGIN = 0.03,
    seed: Annotated[int, typer.Option(min=0, help="seed of the pose noise")] = 0,
    steering_lag: Annotated[float, typer.Option(help="steering time constant (s)")] = 0.2,
    pose_delay: Annotated[float, typer.Option(help="age of the measured pose (s)")] = 0.0,
    settings: _SETTINGS = None,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="no progress on stderr")] = False,
) -> None:
    """Drive the bus along the route in closed loop, replanning as it goes; judge the driven path.

    Exit 0 completed and judged safe, 1 stopped, collided or unsafe, 2 invalid input.
    """
    from busplan.cli.common import parse_overrides, user_errors
    from busplan.planning.online import OnlineSettings
    from busplan.planning.planner import resolve_settings
    from busplan.tools.simulate import SimSettings, drive
    from busplan.world.scenario import load_scenario

    with user_errors():
        _check_outputs(scenario, output, animate)
        sc = load_scenario(scenario)
        overrides = parse_overrides(settings)
        cfg = resolve_settings(sc, None).with_overrides(overrides, source="--set")
        online = OnlineSettings(horizon=horizon, tracking_margin=tracking_margin)
        sim = SimSettings(
            speed=speed,
            replan_spacing=replan_every,
            noise_position=noise,
            noise_heading=heading_noise,
            noise_correlation=noise_correlation,
            seed=seed,
            steering_lag=steering_lag,
            pose_delay=pose_delay,
        )
        if not quiet:
            typer.echo(f"{sc.name}: driving {sc.reference.length:.1f} m of reference ...", err=True)
        result = drive(sc, cfg, online, sim, progress=_progress_reporter(quiet))
        _write_outputs(result, output, animate)
    _echo_summary(sc.name, result, (output, animate))
    if not result.safe:
        raise typer.Exit(1)


def _check_outputs(scenario: Path, output: Path | None, animate: Path | None) -> None:
    """Validate the output paths before anything is computed.

    Guarantees: neither the log nor the animation is the scenario file and both are writable
    (:func:`busplan.cli.common.check_output_path`), and the animation is a ``.gif``; raises a busplan
    error (→ exit 2 inside ``user_errors``) otherwise.
    """
    from busplan.cli.common import check_output_path
    from busplan.core.errors import SettingsError

    for out in (output, animate):
        if out is not None:
            check_output_path(out, scenario)
    if animate is not None and animate.suffix.lower() != ".gif":
        raise SettingsError(f"--animate: {animate}: the animation must be a .gif")


def _progress_reporter(quiet: bool) -> Callable[[DriveProgress], None]:
    """The progress callback of the drive: prints progress lines on stderr (none if ``quiet``).

    Each failed or reused replan (any action but a new plan) gets a line; a status line (time [s],
    route position [m], replans, last planning time [ms]) is printed at the first replan and then
    whenever the bus has passed the next multiple of :data:`PROGRESS_EVERY` metres.
    """
    from busplan.planning.online import ReplanAction

    next_report = [0.0]

    def report(p: DriveProgress) -> None:
        rec = p.record
        if quiet:
            return
        if rec.action is not ReplanAction.NEW_PLAN:
            typer.echo(f"  t = {p.t_s:5.1f} s  {rec.action.value}: {rec.message}", err=True)
        if p.s >= next_report[0] or p.replans == 1:
            kind = "warm" if rec.warm else "cold"
            status = rec.status.value if rec.status is not None else "-"
            typer.echo(
                f"  t = {p.t_s:5.1f} s  s = {p.s:6.1f} / {p.route_end:.1f} m  "
                f"replans {p.replans:4d}  last {1e3 * rec.time_s:6.1f} ms ({kind}, {status})",
                err=True,
            )
            next_report[0] = (p.s // PROGRESS_EVERY + 1) * PROGRESS_EVERY

    return report


def _write_outputs(result: DriveResult, output: Path | None, animate: Path | None) -> None:
    """Write the drive log (JSON) to ``output`` and the animation (GIF) to ``animate``, each if given."""
    from busplan.io.files import write_json

    if output is not None:
        write_json(output, result.to_dict())
    if animate is not None:
        from busplan.viz.animate import animate_drive

        animate_drive(result, animate)


def _echo_summary(name: str, result: DriveResult, written: tuple[Path | None, ...]) -> None:
    """Print the drive's outcome on stdout: status, the judge's verdict on the driven path [m],
    tracking errors [mm] and replan times [ms] (if any replan ran), the judge's problems and the
    files written (``written`` entries that are not None)."""
    from busplan.judge.verify import report_text

    v = result.verdict
    typer.echo(f"{name}: {result.status.value}: {result.message}")
    typer.echo(
        f"  driven path {'safe' if v.safe else 'UNSAFE'}: penetration {v.penetration:.3f} m, clearance "
        f"{v.min_clearance:.3f} m, wheel exit {v.wheel_exit:.3f} m, {report_text(v)}"
    )
    times = sorted(r.record.time_s for r in result.replans)
    if times:
        median = times[len(times) // 2]
        typer.echo(
            f"  tracking error max {1e3 * result.max_lateral_error:.1f} mm, rms "
            f"{1e3 * result.rms_lateral_error:.1f} mm; {len(times)} replans, median "
            f"{1e3 * median:.1f} ms, max {1e3 * times[-1]:.1f} ms"
        )
    for problem in v.problems:
        typer.echo(f"  problem: {problem}")
    for out in written:
        if out is not None:
            typer.echo(f"  wrote {out}")
