"""The ``busplan survey`` command: every turning movement of a map for every vehicle, on a Dask
cluster (docs/survey.md)."""

from __future__ import annotations

import math
import os
import shlex
import sys
from collections import Counter
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from busplan.cli.common import fail, nonempty_path, parse_overrides, user_errors

if TYPE_CHECKING:
    from busplan.survey.store import SurveyStore
    from busplan.survey.tasks import SurveySpec


def register(app: typer.Typer) -> None:
    """Add the ``survey`` command to ``app``."""
    app.command("survey")(survey_command)


def survey_command(
    map_file: Annotated[
        Path,
        typer.Argument(
            metavar="MAP",
            readable=False,
            help="OpenDRIVE (.xodr) or Lanelet2 (.osm) map",
            parser=nonempty_path,
        ),
    ],
    out: Annotated[
        Path,
        typer.Option(
            "--out", metavar="DIR", help="survey directory (resumed if it exists)", parser=nonempty_path
        ),
    ],
    vehicles: Annotated[
        str, typer.Option("--vehicles", metavar="PRESET,...", help="vehicle presets, comma-separated")
    ] = "citybus-12m",
    workers: Annotated[
        int | None,
        typer.Option("--workers", metavar="N", min=1, help="local worker processes (default: the cores)"),
    ] = None,
    scheduler: Annotated[
        str | None,
        typer.Option("--scheduler", metavar="ADDRESS", help="an existing Dask scheduler (tcp://host:8786)"),
    ] = None,
    settings: Annotated[
        list[str] | None,
        typer.Option("--set", metavar="KEY=VALUE", help="a planner setting, e.g. sweepable_is_obstacle=true"),
    ] = None,
    time_limit: Annotated[
        float | None, typer.Option("--time-limit", metavar="S", help="per plan; reached: an error row")
    ] = None,
    min_turn: Annotated[
        float, typer.Option("--min-turn", metavar="DEG", help="least turn of a movement")
    ] = 60.0,
    limit: Annotated[
        int | None, typer.Option("--limit", metavar="N", min=1, help="the first N movements only")
    ] = None,
    no_binary: Annotated[
        bool, typer.Option("--no-binary", help="do not plan sweeping movements again with binary labelling")
    ] = False,
    origin: Annotated[
        str | None, typer.Option("--origin", metavar="LAT,LON", help="Lanelet2 projection origin (degrees)")
    ] = None,
    reports: Annotated[
        bool, typer.Option("--reports", help="also write every plan's report, and index.html linking them")
    ] = False,
) -> None:
    """Plan every turning movement of a map for every vehicle on a Dask cluster; resumable.

    Writes DIR/survey.parquet, survey.csv, summary.md and survey.png. Exit 0 when every row is
    written, 1 when some are errors, 2 for bad input, 130 when interrupted (run again to resume)."""
    from busplan.maps.settings import DEFAULT_ORIGIN
    from busplan.survey.report import figure, index_html, summary
    from busplan.survey.runner import run_survey
    from busplan.survey.tasks import SurveySpec, survey_tasks

    with user_errors():
        _check_options(map_file, out, workers, scheduler, time_limit, min_turn)
        if origin is not None and map_file.suffix.lower() == ".xodr":
            fail("--origin: an OpenDRIVE map carries its own frame; the option is for Lanelet2 maps")
        _require_dask()
        spec = SurveySpec(
            map_file=str(map_file.resolve()),
            vehicles=tuple(v.strip() for v in vehicles.split(",") if v.strip()),
            settings=tuple(parse_overrides(settings).items()),
            time_limit=time_limit,
            min_turn=min_turn,
            limit=limit,
            binary=not no_binary,
            origin=_origin(origin) if origin else DEFAULT_ORIGIN,
            reports=reports,
        )
        if reports:
            _require_bokeh()
        tasks = survey_tasks(spec, str((out / "reports").resolve()))
        if not tasks:
            fail(f"{map_file}: no movement turns ≥ {min_turn:g}°")
        try:
            client, cluster = _client(workers, scheduler)
        except KeyboardInterrupt:
            typer.echo("interrupted while the cluster started: nothing was planned", err=True)
            raise typer.Exit(130) from None
        store = _open_store(out, spec, client, cluster)
    command = "busplan survey " + " ".join(shlex.quote(a) for a in sys.argv[2:])
    try:
        where = scheduler or f"a local cluster of {len(client.scheduler_info()['workers'])} worker processes"
        typer.echo(
            f"survey: {len(tasks)} rows ({len(tasks) // len(spec.vehicles)} movements) on {where}", err=True
        )
        result = run_survey(tasks, store, client, _progress())
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    (out / "summary.md").write_text(summary(spec, result.rows, command), encoding="utf-8")
    if reports:
        (out / "index.html").write_text(index_html(spec, result.rows, out, command), encoding="utf-8")
    if result.rows:
        figure(spec, result.rows, out / "survey.png")
    counts = Counter(str(r["status"]) for r in result.rows)
    typer.echo(
        f"survey: {len(result.rows)} of {len(tasks)} rows ({result.planned} planned now, {result.kept} kept)"
        " in "
        f"{result.wall:.1f} s: " + ", ".join(f"{k} {v}" for k, v in sorted(counts.items()))
    )
    typer.echo(
        f"  wrote {out / 'survey.parquet'}, survey.csv, summary.md" + (", survey.png" if result.rows else "")
    )
    if result.interrupted:
        typer.echo("interrupted: run the same command again to plan the rest", err=True)
        raise typer.Exit(130)
    if counts["error"]:
        raise typer.Exit(1)


def _check_options(
    map_file: Path,
    out: Path,
    workers: int | None,
    scheduler: str | None,
    time_limit: float | None,
    min_turn: float,
) -> None:
    """Exit 2 for options that contradict each other or are out of range, before anything is made."""
    if workers is not None and scheduler is not None:
        fail("--workers and --scheduler: give one (local worker processes, or an existing cluster)")
    if time_limit is not None and not (math.isfinite(time_limit) and time_limit > 0):
        fail(f"--time-limit: expected a positive number of seconds, got {time_limit}")
    if not (math.isfinite(min_turn) and 0.0 <= min_turn <= 360.0):
        fail(f"--min-turn: expected a heading change in degrees from 0 to 360, got {min_turn:g}")
    if not map_file.is_file():
        fail(f"{map_file}: no such file")
    if out.exists() and not out.is_dir():
        fail(f"--out {out}: is a file, not a directory")


def _open_store(out: Path, spec: SurveySpec, client: Any, cluster: Any) -> SurveyStore:
    """The survey's store in ``out``, made only now that the map, the options and the cluster are
    known good (a refused survey leaves no directory); the cluster is closed if it cannot be."""
    from busplan.survey.store import SurveyStore

    try:
        store = SurveyStore(out, spec)
        if spec.reports:
            (out / "reports").mkdir(parents=True, exist_ok=True)
    except BaseException:
        client.close()
        if cluster is not None:
            cluster.close()
        raise
    return store


def _require_dask() -> None:
    try:
        import distributed  # noqa: F401
        import pyarrow  # noqa: F401
    except ImportError as exc:
        fail(
            f"busplan survey needs dask.distributed and pyarrow ({exc}); install them with: "
            "pip install 'busplan[survey]'"
        )


def _require_bokeh() -> None:
    try:
        import bokeh  # noqa: F401
    except ImportError as exc:
        fail(f"--reports needs Bokeh ({exc}); install it with: pip install 'busplan[report]'")


def _origin(text: str) -> tuple[float, float]:
    try:
        lat, lon = (float(v) for v in text.split(","))
    except ValueError:
        fail(f"--origin: expected LAT,LON in degrees, got {text!r}")
    return lat, lon


def _client(workers: int | None, scheduler: str | None) -> tuple[Any, Any]:
    """A client of the scheduler at ``scheduler``, or of a new local cluster of ``workers`` processes
    (default: the cores), one thread each."""
    import logging

    from distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            return Client(scheduler, timeout="10s"), None
        except (OSError, TimeoutError, ValueError) as exc:  # ValueError: not an address
            fail(f"--scheduler {scheduler}: cannot connect ({exc})")
    n = workers or os.cpu_count() or 1
    cluster = LocalCluster(
        n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0", silence_logs=logging.ERROR
    )
    return Client(cluster), cluster


def _progress() -> Any:
    """A progress bar on a terminal (done / total, rate, time to go), plain lines otherwise."""
    tty = sys.stderr.isatty()

    def show(done: int, total: int, planned: int, counts: Counter[str], wall: float) -> None:
        rate = planned / wall if wall > 0 else 0.0
        eta = (total - done) / rate if rate > 0 else math.inf
        eta_text = f"{eta / 60:.1f} min" if math.isfinite(eta) else "?"
        statuses = "  ".join(f"{k} {v}" for k, v in sorted(counts.items()))
        if tty:
            width = 30
            bar = "#" * round(width * done / total) + "-" * (width - round(width * done / total))
            end = "\n" if done == total else ""
            sys.stderr.write(
                f"\r[{bar}] {done}/{total}  {rate:.2f} rows/s  ETA {eta_text}  {statuses}\033[K{end}"
            )
        else:
            sys.stderr.write(f"survey {done}/{total}  {statuses}  {rate:.2f} rows/s  ETA {eta_text}\n")
        sys.stderr.flush()

    return show
