"""The map commands of ``busplan``: ``import-lanelet2`` and ``routes`` (docs/maps.md).

:func:`register` adds them to the typer app (:mod:`busplan.cli.app`). Exit status as for
every command: 0 success, 2 for user errors (missing file, bad ids, no route, lanelet2 missing).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from busplan.cli.common import name_text, nonempty_path, output_file

if TYPE_CHECKING:
    from busplan.maps.labelling import MapWindow
    from busplan.maps.lanelet2 import Lanelet2Map, Route
    from busplan.maps.settings import ImportSettings
    from busplan.world.scenario import Scenario

MapArg = Annotated[
    Path,
    typer.Argument(
        metavar="MAP.osm",
        readable=False,
        help="Lanelet2 map (OSM XML, lat/lon nodes); routes also takes .xodr",
        parser=nonempty_path,
    ),
]
OriginOpt = Annotated[
    str | None,
    typer.Option(
        "--origin",
        metavar="LAT,LON",
        help="projection origin in degrees [default: 49.0,8.4, the Karlsruhe map's]",
    ),
]


# The options of import-lanelet2 that take more than a line.
RouteOpt = Annotated[
    str | None,
    typer.Option(
        "--route",
        metavar="ID,ID,...",
        help="lanelet ids in driving order, each a successor of the one before (-ID: against the "
        "drawn direction)",
    ),
]
ScenarioOutOpt = Annotated[
    Path | None,
    typer.Option(
        "-o",
        "--output",
        metavar="SCENARIO.toml",
        help="scenario file to write [default: lanelet2-FIRST-LAST.toml]",
        parser=output_file,
    ),
]
XodrOutOpt = Annotated[
    Path | None,
    typer.Option(
        "-o",
        "--output",
        metavar="SCENARIO.toml",
        help="scenario file to write [default: xodr-ROAD_LANE-ROAD_LANE-ROAD_LANE.toml]",
        parser=output_file,
    ),
]
LowCurbStripOpt = Annotated[
    float,
    typer.Option(
        "--low-curb-strip",
        metavar="M",
        help="sweepable strip beyond a low curb where no area is mapped [m]",
    ),
]
CurbWithoutSubtypeOpt = Annotated[
    str,
    typer.Option("--curb-without-subtype", metavar="high|low", help="how a curbstone without subtype counts"),
]
LowCurbsAsHighOpt = Annotated[
    bool, typer.Option("--low-curbs-as-high", help="count low curbs as high: nothing is sweepable")
]
AdjacentOpt = Annotated[
    bool,
    typer.Option("--adjacent", help="also make the lanes beside the route (same direction) drivable"),
]
PlotOpt = Annotated[
    Path | None,
    typer.Option(
        "--plot",
        metavar="FIG",
        help="also plan the scenario and draw the plan over the map",
        parser=output_file,
    ),
]


def import_lanelet2(
    map_file: MapArg,
    route: RouteOpt = None,
    from_id: Annotated[int | None, typer.Option("--from", metavar="ID", help="first lanelet")] = None,
    to_id: Annotated[int | None, typer.Option("--to", metavar="ID", help="last lanelet")] = None,
    output: ScenarioOutOpt = None,
    origin: OriginOpt = None,
    low_curb_strip: LowCurbStripOpt = 2.0,
    curb_without_subtype: CurbWithoutSubtypeOpt = "high",
    low_curbs_as_high: LowCurbsAsHighOpt = False,
    adjacent: AdjacentOpt = False,
    name: Annotated[
        str | None, typer.Option("--name", help="scenario name [default: from the ids]", parser=name_text)
    ] = None,
    plot: PlotOpt = None,
) -> None:
    """Import a bus route from a Lanelet2 map as a scenario file (then: busplan check / plan)."""
    from busplan.cli.common import user_errors
    from busplan.maps.lanelet2 import Lanelet2Map, parse_ids, parse_origin
    from busplan.maps.settings import DEFAULT_ORIGIN, ImportSettings

    _check_route_options(route, from_id, to_id)
    with user_errors():
        org = parse_origin(origin) if origin is not None else DEFAULT_ORIGIN
        settings = ImportSettings(
            origin=org,
            low_curb_strip=low_curb_strip,
            curb_without_subtype=curb_without_subtype,
            low_curbs_as_high=low_curbs_as_high,
            adjacent=adjacent,
        )
        ids = parse_ids(route) if route is not None else None
        _check_import_outputs(map_file, output, plot)
        lmap = Lanelet2Map.load(map_file, org)
        for note in lmap.notes:
            typer.echo(f"note: {note}", err=True)
        r = _select_route(lmap, ids, from_id, to_id)
        out = _scenario_path(map_file, output, r)
        doc, scenario, window = lmap.build(r, settings, name=name)
        from busplan.cli.common import write_scenario

        write_scenario(out, doc, _import_header(map_file, r, settings))
    _echo_import_summary(out, r, doc, scenario)
    for note in window.notes:
        typer.echo(f"note: {note}")
    if plot is not None:
        _plan_and_plot(scenario, window, settings, plot)


def _check_route_options(route: str | None, from_id: int | None, to_id: int | None) -> None:
    """Exit 2 unless the route is given exactly one way: ``--route`` alone, or ``--from`` with ``--to``.

    Guarantees on return: either ``route`` is set, or both ``from_id`` and ``to_id`` are.
    """
    from busplan.cli.common import fail

    if (route is None) == (from_id is None and to_id is None):
        fail("give the route either as --route ID,ID,... or as --from ID --to ID (one of the two)")
    if route is None and (from_id is None or to_id is None):
        fail("--from and --to go together: give both lanelet ids")


def _check_import_outputs(map_file: Path, output: Path | None, plot: Path | None) -> None:
    """Validate the given output paths before the map is read.

    Guarantees: neither the scenario file nor the figure is the map and both are writable, the
    scenario file ends in ``.toml`` and the figure in a format it can be drawn in; raises a busplan
    error, or exits 2, otherwise.
    """
    from busplan.cli.common import check_figure_path, check_output_path, fail

    if output is not None:
        check_output_path(output, map_file)
    if plot is not None:
        check_figure_path(plot, map_file)
    if output is not None and output.suffix.lower() != ".toml":
        fail(f"{output}: the scenario is written as TOML; give a file name ending in .toml")


def _select_route(lmap: Lanelet2Map, ids: list[int] | None, from_id: int | None, to_id: int | None) -> Route:
    """The route: along the listed lanelet ``ids`` if given, else the one from ``from_id`` to ``to_id``
    (both set then, :func:`_check_route_options`); raises a map error if there is no such route."""
    if ids is not None:
        return lmap.route_along(ids)
    assert from_id is not None and to_id is not None  # _check_route_options
    return lmap.route_between(from_id, to_id)


def _scenario_path(map_file: Path, output: Path | None, route: Route) -> Path:
    """The scenario file to write: ``output``, or ``lanelet2-FIRST-LAST.toml`` in the working directory
    (checked: not the map, writable, and a default name replaces no file but an import's)."""
    from busplan.cli.common import check_default_scenario_path, check_output_path

    out = output or Path(f"lanelet2-{route.ids[0]}-{route.ids[-1]}.toml")
    check_output_path(out, map_file)
    if output is None:
        check_default_scenario_path(out)
    return out


def _import_header(map_file: Path, route: Route, settings: ImportSettings) -> str:
    """The scenario file's header comment: the command line that reproduces the import (only the
    options that differ from their defaults), and a note that the file may be edited."""
    from busplan.maps.settings import DEFAULT_ORIGIN, ImportSettings

    org = settings.origin
    options = [f"--route {route.label()}"]
    if org != DEFAULT_ORIGIN:
        options.append(f"--origin {org[0]:g},{org[1]:g}")
    if settings.low_curb_strip != ImportSettings.low_curb_strip:
        options.append(f"--low-curb-strip {settings.low_curb_strip:g}")
    if settings.curb_without_subtype != ImportSettings.curb_without_subtype:
        options.append(f"--curb-without-subtype {settings.curb_without_subtype}")
    options += ["--low-curbs-as-high"] * settings.low_curbs_as_high + ["--adjacent"] * settings.adjacent
    return (
        f"Imported by: busplan import-lanelet2 {map_file.name} {' '.join(options)}\n"
        "Edit freely; 'busplan check' validates the file."
    )


def _echo_import_summary(out: Path, route: Route, doc: dict[str, Any], scenario: Scenario) -> None:
    """Print the ``wrote ...`` line: the route, the reference's length [m] and net turn [deg], and the
    number of regions per label."""
    import numpy as np

    from busplan.maps.reference import turn_angle

    counts = {
        label: sum(1 for reg in doc["regions"] if reg["label"] == label)
        for label in ("drivable", "sweepable", "obstacle")
    }
    ref = scenario.reference
    turn = math.degrees(turn_angle(ref.position(np.linspace(0.0, ref.length, 400))))
    typer.echo(
        f"wrote {out}: route {route.label()}, reference {ref.length:.1f} m turning {turn:+.0f}°, regions "
        + ", ".join(f"{k} {v}" for k, v in counts.items())
    )


def _plan_and_plot(scenario: Scenario, window: MapWindow, settings: ImportSettings, plot: Path) -> None:
    """``--plot``: plan the imported scenario, draw the plan over the map to ``plot`` and print the
    outcome (status, the judge's clearance [m] and report); errors exit 2."""
    from busplan.cli.common import user_errors
    from busplan.judge.verify import report_text
    from busplan.maps.figure import figure_route
    from busplan.planning.planner import plan as run_plan
    from busplan.planning.session import planning_session
    from busplan.viz.plotting import save_figure

    with user_errors():
        with planning_session():
            result = run_plan(scenario)
        save_figure(figure_route(scenario, result, window, settings), plot)
    typer.echo(f"planned: {result.status.value}: {result.message}")
    v = result.verdict
    if v is not None:
        typer.echo(f"  clearance {v.min_clearance:.3f} m, {report_text(v)}")
    typer.echo(f"wrote {plot}")


def routes(
    map_file: MapArg,
    min_turn: Annotated[
        float, typer.Option("--min-turn", metavar="DEG", help="least heading change of a route [deg]")
    ] = 60.0,
    limit: Annotated[int, typer.Option("--limit", metavar="N", min=1, help="list at most N routes")] = 20,
    min_length: Annotated[
        float | None,
        typer.Option("--min-length", metavar="M", help="least route length [m] (Lanelet2) [default: 30]"),
    ] = None,
    max_lanelets: Annotated[
        int | None,
        typer.Option(
            "--max-lanelets", metavar="N", min=2, help="most lanelets in a route (Lanelet2) [default: 8]"
        ),
    ] = None,
    origin: OriginOpt = None,
) -> None:
    """List candidate bus routes through intersections that turn, for import-lanelet2 --route; for
    an OpenDRIVE map (.xodr), every junction's turning movements of driving lanes."""
    from busplan.cli.common import user_errors
    from busplan.maps.lanelet2 import Lanelet2Map, parse_origin
    from busplan.maps.routes import RouteSearch, candidate_routes
    from busplan.maps.settings import DEFAULT_ORIGIN

    if map_file.suffix.lower() == ".xodr":
        from busplan.cli.common import fail

        if not (math.isfinite(min_turn) and 0.0 <= min_turn <= 360.0):
            fail(f"--min-turn: expected a heading change in degrees from 0 to 360, got {min_turn:g}")
        if origin is not None:
            fail("--origin: an OpenDRIVE map carries its own frame; the option is for Lanelet2 maps")
        if min_length is not None or max_lanelets is not None:
            fail(
                "--min-length and --max-lanelets shape Lanelet2 routes; an OpenDRIVE map lists its movements"
            )
        _xodr_routes(map_file, min_turn, limit)
        return
    min_length = 30.0 if min_length is None else min_length
    max_lanelets = 8 if max_lanelets is None else max_lanelets
    with user_errors():
        org = parse_origin(origin) if origin is not None else DEFAULT_ORIGIN
        lmap = Lanelet2Map.load(map_file, org)
        search = RouteSearch(min_turn=min_turn, min_length=min_length, max_lanelets=max_lanelets, limit=limit)
        found = candidate_routes(lmap, search)
    for note in lmap.notes:
        typer.echo(f"note: {note}", err=True)
    if not found:
        typer.echo(f"no route of 2–{max_lanelets} lanelets, ≥ {min_length:g} m, turns ≥ {min_turn:g}°")
        return
    typer.echo(f"{'length [m]':>10}  {'max curv. [1/m]':>15}  {'turn [deg]':>10}  lanelets (--route)")
    for c in found:
        typer.echo(f"{c.length:10.1f}  {c.max_curvature:15.3f}  {c.turn:+10.0f}  {c.route.label()}")


def _xodr_routes(map_file: Path, min_turn: float, limit: int) -> None:
    """``busplan routes MAP.xodr``: the movements turning at least ``min_turn`` degrees (0: all),
    at most ``limit`` of them, as a table: junction, turn [deg], connecting lane length [m] and the
    movement ROAD:LANE>ROAD:LANE>ROAD:LANE (incoming, connecting, outgoing)."""
    from busplan.cli.common import user_errors
    from busplan.maps.xodr import load_opendrive
    from busplan.maps.xodr_routes import turning_movements

    with user_errors():
        moves = [m for m in turning_movements(load_opendrive(map_file)) if abs(m.turn) >= min_turn]
    if not moves:
        typer.echo(f"no movement of driving lanes turns ≥ {min_turn:g}°")
        return
    typer.echo(
        f"{'junction':>8}  {'turn [deg]':>10}  {'length [m]':>10}  movement (incoming>connecting>outgoing)"
    )
    for m in moves[:limit]:
        typer.echo(f"{m.junction:>8}  {m.turn:+10.0f}  {m.length:10.1f}  {m.label()}")
    if len(moves) > limit:
        typer.echo(f"... and {len(moves) - limit} more (--limit)")


def import_opendrive(
    map_file: Annotated[
        Path, typer.Argument(metavar="MAP.xodr", readable=False, help="OpenDRIVE map", parser=nonempty_path)
    ],
    route: Annotated[
        str,
        typer.Option(
            "--route",
            metavar="ROAD:LANE>ROAD:LANE>ROAD:LANE",
            help="a movement, as `busplan routes` lists it",
        ),
    ],
    output: XodrOutOpt = None,
    kerb_strip: Annotated[
        float,
        typer.Option("--kerb-strip", metavar="M", help="sweepable strip of a sidewalk beyond its kerb [m]"),
    ] = 1.0,
    vehicle: Annotated[
        str, typer.Option("--vehicle", metavar="PRESET", help="the scenario's bus")
    ] = "citybus-12m",
    settings: Annotated[
        list[str] | None,
        typer.Option(
            "--set",
            metavar="KEY=VALUE",
            help="an import setting (docs/maps.md), e.g. sweepable=shoulder,border or max_kerb_height=0.15",
        ),
    ] = None,
) -> None:
    """Import a junction's turning movement from an OpenDRIVE map as a scenario file."""
    from busplan.cli.common import fail, parse_overrides, user_errors
    from busplan.maps.xodr import load_opendrive
    from busplan.maps.xodr_import import XodrSettings, movement_document
    from busplan.maps.xodr_routes import turning_movements

    with user_errors():
        if not (math.isfinite(kerb_strip) and kerb_strip >= 0):
            fail(f"--kerb-strip: expected a width in metres ≥ 0, got {kerb_strip}")
        _check_import_outputs(map_file, output, None)
        # the settings first: a typo in --set is reported before a large map is read
        cfg = XodrSettings(kerb_strip=kerb_strip).with_overrides(parse_overrides(settings))
        odr = load_opendrive(map_file)
        found = [m for m in turning_movements(odr) if m.label() == route.strip()]
        if not found:
            hint = f"`busplan routes {map_file}` lists them"
            fail(f"{map_file}: --route {route}: no such movement of driving lanes; {hint}")
        mv = found[0]
        out = output or Path(f"xodr-{mv.label().replace('>', '-').replace(':', '_')}.toml")
        from busplan.cli.common import check_default_scenario_path, check_output_path

        check_output_path(out, map_file)
        if output is None:
            check_default_scenario_path(out)
        doc = movement_document(odr, mv, cfg, preset=vehicle)
        options = f"--route '{mv.label()}'" + (f" --kerb-strip {kerb_strip:g}" if kerb_strip != 1.0 else "")
        options += f" --vehicle {vehicle}" if vehicle != "citybus-12m" else ""
        options += "".join(f" --set {item}" for item in settings or [])
        command = f"busplan import-opendrive {map_file.name} {options}"
        header = f"Generated by: {command}\nEdit freely; busplan check validates it."
        from busplan.cli.common import write_scenario

        write_scenario(out, doc, header)
    counts = {
        lab: sum(1 for r in doc["regions"] if r["label"] == lab)
        for lab in ("drivable", "sweepable", "obstacle")
    }
    typer.echo(
        f"wrote {out}: junction {mv.junction}, movement {mv.label()} ({mv.turn:+.0f}°), regions "
        + ", ".join(f"{k} {v}" for k, v in counts.items())
    )


def register(app: typer.Typer) -> None:
    """Add the commands ``import-lanelet2``, ``import-opendrive`` and ``routes`` to ``app``."""
    app.command("import-lanelet2")(import_lanelet2)
    app.command("import-opendrive")(import_opendrive)
    app.command("routes")(routes)
