"""The map commands of ``busplan``: ``import-lanelet2`` and ``routes`` (docs/maps.md).

:func:`register` adds them to the typer app (:mod:`busplan.cli.app`). Exit status as for
every command: 0 success, 2 for user errors (missing file, bad ids, no route, lanelet2 missing).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import IO, Annotated

import typer

MapArg = Annotated[
    Path, typer.Argument(metavar="MAP.osm", readable=False, help="Lanelet2 map (OSM XML, lat/lon nodes)")
]
OriginOpt = Annotated[
    str | None,
    typer.Option(
        "--origin",
        metavar="LAT,LON",
        help="projection origin in degrees [default: 49.0,8.4, the Karlsruhe map's]",
    ),
]


def import_lanelet2(
    map_file: MapArg,
    route: Annotated[
        str | None,
        typer.Option(
            "--route",
            metavar="ID,ID,...",
            help="lanelet ids in driving order, each a successor of the one before (-ID: against the "
            "drawn direction)",
        ),
    ] = None,
    from_id: Annotated[int | None, typer.Option("--from", metavar="ID", help="first lanelet")] = None,
    to_id: Annotated[int | None, typer.Option("--to", metavar="ID", help="last lanelet")] = None,
    output: Annotated[
        Path | None,
        typer.Option(
            "-o",
            "--output",
            metavar="SCENARIO.toml",
            help="scenario file to write [default: lanelet2-FIRST-LAST.toml]",
        ),
    ] = None,
    origin: OriginOpt = None,
    low_curb_strip: Annotated[
        float,
        typer.Option(
            "--low-curb-strip",
            metavar="M",
            help="sweepable strip beyond a low curb where no area is mapped [m]",
        ),
    ] = 2.0,
    curb_without_subtype: Annotated[
        str,
        typer.Option(
            "--curb-without-subtype", metavar="high|low", help="how a curbstone without subtype counts"
        ),
    ] = "high",
    low_curbs_as_high: Annotated[
        bool, typer.Option("--low-curbs-as-high", help="count low curbs as high: nothing is sweepable")
    ] = False,
    adjacent: Annotated[
        bool,
        typer.Option("--adjacent", help="also make the lanes beside the route (same direction) drivable"),
    ] = False,
    name: Annotated[str | None, typer.Option("--name", help="scenario name [default: from the ids]")] = None,
    plot: Annotated[
        Path | None,
        typer.Option("--plot", metavar="FIG", help="also plan the scenario and draw the plan over the map"),
    ] = None,
) -> None:
    """Import a bus route from a Lanelet2 map as a scenario file (then: busplan check / plan)."""
    from busplan.cli.common import check_output_path, fail, user_errors
    from busplan.io.files import atomic_write
    from busplan.judge.verify import report_text
    from busplan.maps.lanelet2 import Lanelet2Map, parse_ids, parse_origin
    from busplan.maps.settings import DEFAULT_ORIGIN, ImportSettings
    from busplan.maps.toml_writer import dumps

    if (route is None) == (from_id is None and to_id is None):
        fail("give the route either as --route ID,ID,... or as --from ID --to ID (one of the two)")
    if route is None and (from_id is None or to_id is None):
        fail("--from and --to go together: give both lanelet ids")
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
        for target in (output, plot):
            if target is not None:
                check_output_path(target, map_file)
        if output is not None and output.suffix.lower() != ".toml":
            fail(f"{output}: the scenario is written as TOML; give a file name ending in .toml")
        lmap = Lanelet2Map.load(map_file, org)
        for note in lmap.notes:
            typer.echo(f"note: {note}", err=True)
        if ids is not None:
            r = lmap.route_along(ids)
        elif from_id is not None and to_id is not None:
            r = lmap.route_between(from_id, to_id)
        out = output or Path(f"lanelet2-{r.ids[0]}-{r.ids[-1]}.toml")
        check_output_path(out, map_file)
        doc, scenario, window = lmap.build(r, settings, name=name)
        options = [f"--route {r.label()}"]
        if org != DEFAULT_ORIGIN:
            options.append(f"--origin {org[0]:g},{org[1]:g}")
        if low_curb_strip != ImportSettings.low_curb_strip:
            options.append(f"--low-curb-strip {low_curb_strip:g}")
        if curb_without_subtype != ImportSettings.curb_without_subtype:
            options.append(f"--curb-without-subtype {curb_without_subtype}")
        options += ["--low-curbs-as-high"] * low_curbs_as_high + ["--adjacent"] * adjacent
        header = (
            f"Imported by: busplan import-lanelet2 {map_file.name} {' '.join(options)}\n"
            "Edit freely; 'busplan check' validates the file."
        )
        data = dumps(doc, header=header).encode("utf-8")

        def write(fh: IO[bytes]) -> None:
            fh.write(data)

        atomic_write(out, write)
    counts = {
        label: sum(1 for reg in doc["regions"] if reg["label"] == label)
        for label in ("drivable", "sweepable", "obstacle")
    }
    ref = scenario.reference
    import numpy as np

    from busplan.maps.reference import turn_angle

    turn = math.degrees(turn_angle(ref.position(np.linspace(0.0, ref.length, 400))))
    typer.echo(
        f"wrote {out}: route {r.label()}, reference {ref.length:.1f} m turning {turn:+.0f}°, regions "
        + ", ".join(f"{k} {v}" for k, v in counts.items())
    )
    for note in window.notes:
        typer.echo(f"note: {note}")
    if plot is not None:
        from busplan.maps.figure import figure_route
        from busplan.planning.planner import plan as run_plan
        from busplan.viz.plotting import save_figure

        with user_errors():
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
        float, typer.Option("--min-length", metavar="M", help="least route length [m]")
    ] = 30.0,
    max_lanelets: Annotated[
        int, typer.Option("--max-lanelets", metavar="N", min=2, help="most lanelets in a route")
    ] = 8,
    origin: OriginOpt = None,
) -> None:
    """List candidate bus routes through intersections that turn, for import-lanelet2 --route."""
    from busplan.cli.common import user_errors
    from busplan.maps.lanelet2 import Lanelet2Map, parse_origin
    from busplan.maps.routes import RouteSearch, candidate_routes
    from busplan.maps.settings import DEFAULT_ORIGIN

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


def register(app: typer.Typer) -> None:
    """Add the commands ``import-lanelet2`` and ``routes`` to ``app``."""
    app.command("import-lanelet2")(import_lanelet2)
    app.command("routes")(routes)
