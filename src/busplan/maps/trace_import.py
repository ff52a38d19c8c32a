"""A scenario skeleton from a recorded trace: the reference read from the trace file and a
drivable corridor along it (``busplan import-trace``, docs/traces.md).

The scenario refers to the trace by a path relative to the scenario's folder (``reference.file``)
rather than copying its points, so ``busplan check`` reads, smooths and reports the deviation again
from the recording itself. For geographic input the local frame's origin is written out
(``reference.origin``), so that regions added later keep their place whatever is done to the trace.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from busplan.core.errors import ScenarioError
from busplan.world.scenario import Scenario, scenario_from_dict
from busplan.world.traces import TraceError, read_trace

#: Default half-width of the drivable corridor [m] (a 4 m lane).
DEFAULT_HALF_WIDTH = 2.0
#: Decimals of the numbers written, the origin's degrees among them (1e-9° is 0.1 mm).
ORIGIN_DIGITS = 9


@dataclass(frozen=True)
class TraceImport:
    """What ``import-trace`` is asked for: trace (the file), out (the scenario to write), smoothing
    and spacing [m] (None: off, the default), half_width: the corridor's half-width [m], topic,
    shape_id, origin (lat, lon) [deg] as for ``[reference]``, vehicle: a preset name."""

    trace: Path
    out: Path
    smoothing: float | None = None
    spacing: float | None = None
    half_width: float = DEFAULT_HALF_WIDTH
    topic: str | None = None
    shape_id: str | None = None
    origin: tuple[float, float] | None = None
    vehicle: str = "citybus-12m"


def trace_document(job: TraceImport) -> tuple[dict[str, Any], Scenario]:
    """The scenario document of ``job`` and the scenario it loads as (checked as ``busplan check``
    would, relative to ``job.out``'s folder). Raises :class:`ScenarioError` (naming the trace and
    the option at fault) when it does not load, e.g. a corridor too narrow for the bus."""
    if not job.half_width > 0:
        raise ScenarioError(f"--half-width must be a positive width in metres, got {job.half_width!r}")
    origin = job.origin
    if origin is None:  # pin the frame of geographic input: the first point, as read_trace chooses
        try:
            origin = read_trace(job.trace, topic=job.topic, shape_id=job.shape_id).origin
        except TraceError as exc:  # its advice in the command's options
            raise TraceError(_options_for_fields(str(exc))) from None
    if origin is not None:  # as the file will hold it
        origin = (round(origin[0], ORIGIN_DIGITS), round(origin[1], ORIGIN_DIGITS))
    folder = job.out.resolve().parent
    reference: dict[str, Any] = {"file": os.path.relpath(job.trace.resolve(), folder)}
    for key, value in (
        ("topic", job.topic),
        ("shape_id", job.shape_id),
        ("origin", None if origin is None else [origin[0], origin[1]]),
        ("smoothing", job.smoothing),
        ("spacing", job.spacing),
    ):
        if value is not None:
            reference[key] = value
    doc: dict[str, Any] = {
        "name": job.out.stem,
        "description": f"The trace {job.trace.name} with a drivable corridor of ±{job.half_width:g} m.",
        "vehicle": {"preset": job.vehicle},
        "reference": reference,
        "regions": [
            {
                "label": "drivable",
                "name": "corridor",
                "band": {"right": -job.half_width, "left": job.half_width},
            }
        ],
    }
    try:
        return doc, scenario_from_dict(doc, file=str(job.out), default_name=job.out.stem)
    except ScenarioError as exc:
        raise _in_options(exc, job) from None


#: The scenario fields import-trace fills from its options (None: from the trace itself).
_FIELD_OPTIONS: dict[str, str | None] = {
    "reference.file": None,
    "reference.points": None,
    "reference.smoothing": "--smoothing",
    "reference.spacing": "--spacing",
    "reference.topic": "--topic",
    "reference.shape_id": "--shape-id",
    "reference.origin": "--origin",
    "vehicle.preset": "--vehicle",
    "vehicle": "--vehicle",
}


def _options_for_fields(text: str) -> str:
    """``text`` with each scenario field that an option fills named as that option."""
    for name, option in _FIELD_OPTIONS.items():
        if option is not None:
            text = text.replace(f"{name} = ", f"{option} ").replace(name, option)
    return text


def _in_options(exc: ScenarioError, job: TraceImport) -> ScenarioError:
    """``exc`` (about the document written to job.out, not yet on disk) told in the command's terms:
    the trace's name, and the option a field came from (a corridor too narrow: --half-width)."""
    reason = _options_for_fields(exc.reason)
    field = exc.field or ""
    option = _FIELD_OPTIONS.get(field, "--half-width" if field.startswith("regions") else field or None)
    return ScenarioError(reason, file=str(job.trace), field=option)
