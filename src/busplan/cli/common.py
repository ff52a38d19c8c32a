"""Helpers shared by the ``busplan`` commands: user errors → ``error: <message>`` on stderr and exit
status 2 (no traceback), safe output paths, the scenario summary and argument types. Command modules
import these; none imports the app (:mod:`busplan.cli.app`).
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO, TYPE_CHECKING, Annotated, Any, NoReturn

import typer

from busplan.core.errors import BusplanError, InputFileError, SettingsError
from busplan.io.files import check_writable

if TYPE_CHECKING:
    from busplan.world.scenario import Scenario

# The commands import numpy, the planner and the rest of the domain when they run, not here:
# `busplan --help` and the argument parsing then start without loading them.

#: Exit status of user errors (the same as typer's usage errors).
EXIT_USER_ERROR = 2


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
        if not is_validation_error(exc):
            raise
        fail(str(exc))


def is_validation_error(exc: BaseException) -> bool:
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


def check_report_path(output: Path, *inputs: Path) -> None:
    """:func:`check_output_path`, and a report is an ``.html`` file."""
    check_output_path(output, *inputs)
    if output.suffix.lower() not in (".html", ".htm"):
        raise InputFileError(f"{output}: a report is an .html file, got {output.suffix or '(no suffix)'!r}")


def check_bag_path(output: Path, *inputs: Path) -> None:
    """:func:`check_output_path`, and a plan bag is one ``.mcap`` file."""
    check_output_path(output, *inputs)
    if output.suffix.lower() != ".mcap":
        raise InputFileError(
            f"{output}: a plan bag is one MCAP file (.mcap), got {output.suffix or '(no suffix)'!r}"
        )


def check_figure_path(output: Path, *inputs: Path) -> None:
    """:func:`check_output_path`, and the figure type must be one busplan writes."""
    from busplan.viz.plotting import FORMATS

    check_output_path(output, *inputs)
    if output.suffix.lower().lstrip(".") not in FORMATS:
        raise InputFileError(
            f"{output}: unsupported figure type {output.suffix or '(none)'!r}; use one of "
            + ", ".join(f".{f}" for f in FORMATS)
        )


def _reference_summary(sc: Scenario) -> str:
    """The line on the reference's source and smoothing ('' for points used as they are)."""
    return sc.reference_info.summary() if sc.reference_info is not None else ""


def describe_reference(sc: Scenario) -> str:
    """Where the reference came from and how far smoothing moved it (one line)."""
    return _reference_summary(sc) or "the given points, not smoothed"


def write_scenario(out: Path, doc: dict[str, Any], header: str, *, digits: int = 3) -> None:
    """Write the scenario document ``doc`` as TOML (UTF-8) with ``header`` to ``out``, atomically (the
    file is complete or untouched); numbers rounded to ``digits`` decimals."""
    from busplan.io.files import atomic_write
    from busplan.maps.toml_writer import dumps

    data = dumps(doc, header=header, digits=digits).encode("utf-8")

    def write(fh: IO[bytes]) -> None:
        fh.write(data)

    atomic_write(out, write)


def describe_scenario(sc: Scenario) -> str:
    """A short, human-readable summary of a scenario (several lines)."""
    import numpy as np
    import shapely

    from busplan.core.vehicle import ArticulatedBus
    from busplan.world.scenario import Label, start_articulation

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
    joint = limit = phi = ""
    axle = "rear axle"
    if isinstance(bus, ArticulatedBus):
        joint = f"joint {bus.joint_offset:.2f} m behind the middle axle, "
        joint += f"rear wheelbase {bus.rear_wheelbase:.2f} m, "
        limit = f", max articulation {bus.max_articulation:g} rad"
        phi = f", articulation {start_articulation(bus, st):.4f} rad"
        axle = "middle axle"
    station = f"s {st.station:g} m, " if st.station else ""
    lines = [
        f"scenario   {sc.name}" + (f"  [{sc.source}]" if sc.source else ""),
        *([f"           {sc.description}"] if sc.description else []),
        f"reference  length {path.length:.2f} m, {len(path.waypoints)} waypoints; "
        f"max |curvature| {k_max:.4f} 1/m{radius} at s = {s[j]:.2f} m",
        *([f"           {info}"] if (info := _reference_summary(sc)) else []),
        f"regions    {len(sc.regions)}: " + ", ".join(per_label) + "  (area of each label's union)",
        f"bus        {bus.name}: length {bus.length:.2f} m, width {bus.width:.2f} m, wheelbase "
        f"{bus.wheelbase:.2f} m, {joint}overhangs {bus.front_overhang:.2f} m front / "
        f"{bus.rear_overhang:.2f} m rear; "
        f"max curvature {bus.max_curvature:g} 1/m, max curvature rate {bus.max_curvature_rate:g} 1/m²{limit}",
        f"start      {station}e_y {st.lateral_offset:.3f} m, e_psi {st.heading_error:.4f} rad, curvature "
        f"{st.curvature:.4f} 1/m{phi}; {axle} at ({x:.2f}, {y:.2f}) m, heading {heading:.4f} rad",
        f"planner    {planner}",
    ]
    if sc.stop is not None:
        t = sc.stop
        doors = ", ".join(f"{d:g}" for d in t.doors_of(bus))
        where = f"marker ({t.marker[0]:.2f}, {t.marker[1]:.2f}) m ± {t.position_tolerance:g} m"
        window = f"gap {t.gap[0]:g}–{t.gap[1]:g} m; heading ± {math.degrees(t.heading_tolerance):.2f}°"
        ends = "departs" if t.depart else "ends at the stop"
        line = f"stop       {t.side} kerb {t.line.length:.1f} m, {where}; doors {doors} m behind the front; "
        lines.insert(-1, line + f"{window}; {ends}")
    return "\n".join(lines)


ScenarioArg = Annotated[
    Path, typer.Argument(metavar="SCENARIO", readable=False, help="scenario file (.toml or .json)")
]
VehicleOption = Annotated[
    str | None,
    typer.Option(
        "--vehicle",
        metavar="PRESET",
        help="use this vehicle preset instead of the scenario's (citybus-12m, articulated-18m, ...)",
    ),
]


def load_for(scenario: Path, vehicle: str | None) -> Scenario:
    """The scenario file, with the bus of preset ``vehicle`` when given (its start checked again for
    that bus: :func:`busplan.world.scenario.with_vehicle`)."""
    from busplan.core.vehicle import vehicle_preset
    from busplan.world.scenario import load_scenario, with_vehicle

    sc = load_scenario(scenario)
    return sc if vehicle is None else with_vehicle(sc, vehicle_preset(vehicle))


def parse_overrides(settings: list[str] | None) -> dict[str, str]:
    """The ``--set KEY=VALUE`` items as a mapping key → raw value string.

    Keys are stripped of surrounding blanks, values kept verbatim (a later item wins for a repeated
    key); raises :class:`SettingsError` for an item without ``=`` or with a blank key.
    """
    overrides: dict[str, str] = {}
    for item in settings or []:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise SettingsError(f"--set expects KEY=VALUE, got {item!r}")
        overrides[key.strip()] = value
    return overrides
