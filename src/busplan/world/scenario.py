"""Scenarios: the bus, the reference path, the start state and the labelled regions.

This module holds the in-memory scenario (:class:`Scenario`) and reads scenario files (TOML or JSON,
docs/scenario-format.md) with :func:`load_scenario`. Reading happens in three steps, each with its
own errors, all raised as :class:`ScenarioError` naming the file and the field path
(``regions[3].polygon``, 0-based):

1. text: the file must exist (else :class:`InputFileError`), be UTF-8, non-empty, valid TOML/JSON;
2. structure: a pydantic schema with strict types and no unknown keys (:func:`scenario_from_dict`);
3. meaning: the bus, the reference path, simple polygons (or bands along the path), at least one
   drivable region, and a start pose whose body is in allowed space and wheelbase in drivable space.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import re
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import shapely
from numpy.typing import ArrayLike, NDArray
from pydantic import BaseModel, ConfigDict, Field, ValidationError
from shapely.geometry import Polygon
from shapely.geometry.polygon import orient

from busplan.core.errors import InputFileError, ScenarioError, VehicleError
from busplan.core.geometry import ReferencePath
from busplan.core.input_files import MAX_INTEGER_DIGITS, parse_json, regular_file
from busplan.core.vehicle import ARTICULATED_PRESETS, PRESETS, ArticulatedBus, Bus, Vehicle
from busplan.world.labels import Label, Region
from busplan.world.reference_source import ReferenceFieldError, ReferenceInfo, ReferenceSpec, build_reference
from busplan.world.space import labelled_space
from busplan.world.stop import (
    DEFAULT_GAP,
    DEFAULT_HEADING_TOLERANCE,
    KERB_MAX_TURN,
    MARKER_ON_KERB,
    Stop,
    default_doors,
)
from busplan.world.traces import TraceError

#: Sampling step of band regions along the reference [m].
BAND_STEP = 0.25
#: Bands are clamped to stations [−BAND_MARGIN, length + BAND_MARGIN] [m].
BAND_MARGIN = 20.0
#: Tolerance of the start-pose containment check [m].
START_TOLERANCE = 1e-6


@dataclass(frozen=True)
class StartState:
    """Rear-axle (articulated bus: middle-axle) start state: lateral_offset e_y [m] (left positive),
    heading_error e_ψ [rad], curvature u_0 [1/m], for an articulated bus articulation_angle φ_0
    [rad] (None: the steady value of the start curvature), and the station s_0 [m] of the reference
    where the bus starts (default 0; a reference may begin behind the bus, e.g. so that a long bus
    starting in a curve has its rear on the curve)."""

    lateral_offset: float = 0.0
    heading_error: float = 0.0
    curvature: float = 0.0
    articulation_angle: float | None = None
    station: float = 0.0


@dataclass(frozen=True)
class Scenario:
    """Everything a plan needs. ``planner`` holds the file's [planner] overrides (setting name →
    value), applied on top of the defaults by :func:`busplan.plan` unless settings are given."""

    name: str
    bus: Vehicle
    reference: ReferencePath
    regions: tuple[Region, ...]
    start: StartState = field(default_factory=StartState)
    description: str = ""
    planner: dict[str, Any] = field(default_factory=dict)
    source: str | None = None
    #: the bus stop, where the plan docks at a platform kerb (None: no stop)
    stop: Stop | None = None
    #: where the reference came from and how it was smoothed (None: built in code from points)
    reference_info: ReferenceInfo | None = None
    #: Objects derived from this scenario alone, made once by their makers (e.g. the judge's
    #: prepared space), keyed by their type; never pickled, never compared.
    memo: dict[Any, Any] = field(default_factory=lambda: Memo(), init=False, repr=False, compare=False)

    def start_pose(self) -> tuple[float, float, float]:
        """Cartesian rear-axle pose at the start: x [m], y [m], heading [rad]."""
        return start_pose(self.reference, self.start)


class Memo(dict[Any, Any]):
    """A scenario's memo of derived objects: a dict that pickles (and copies) as an empty one, so a
    scenario sent to another process carries only its data."""

    def __reduce__(self) -> tuple[type[Memo], tuple[()]]:
        return (Memo, ())


def with_vehicle(scenario: Scenario, bus: Vehicle) -> Scenario:
    """``scenario`` with another bus, its start checked again for it (as :func:`load_scenario`
    checks a file's: the body out of obstacles, the wheels in drivable space; an articulation angle
    given for the old bus is dropped for a rigid one). Raises :class:`ScenarioError` naming the
    scenario's file and ``start`` where the new bus does not fit."""
    start = scenario.start
    if not isinstance(bus, ArticulatedBus) and start.articulation_angle is not None:
        start = dataclasses.replace(start, articulation_angle=None)
    builder = _Builder(scenario.source)
    builder.check_articulation(bus, start)
    builder.check_start(bus, scenario.reference, start, scenario.regions)
    if scenario.stop is not None:
        builder.check_doors(scenario.stop.doors_of(bus), bus)
    return dataclasses.replace(scenario, bus=bus, start=start)


# ---------------------------------------------------------------------- pose helpers
def start_pose(reference: ReferencePath, start: StartState) -> tuple[float, float, float]:
    """Rear axle at γ(s_0) + e_y·n(s_0), heading ψr(s_0) + e_ψ → (x [m], y [m], heading [rad])."""
    s0 = start.station
    p = reference.to_cartesian(s0, start.lateral_offset)
    return float(p[0]), float(p[1]), float(reference.heading(s0)) + start.heading_error


def place(points: ArrayLike, x: float, y: float, heading: float) -> NDArray[np.float64]:
    """Vehicle-frame points (N×2) [m] → Cartesian, for the rear axle at (x, y) [m] with ``heading`` [rad]."""
    pts = np.asarray(points, dtype=float)
    c, s = math.cos(heading), math.sin(heading)
    return pts @ np.array([[c, s], [-s, c]]) + np.array([x, y])


def body_outlines(
    bus: Vehicle, x: float, y: float, heading: float, articulation: float = 0.0
) -> list[tuple[str, NDArray[np.float64]]]:
    """(part name, Cartesian outline) of the body parts that must stay out of obstacles, the
    planning axle at (x, y) [m] with ``heading`` [rad]: the body; for an articulated bus the front
    section, the rear section and the bellows at ``articulation`` φ [rad]."""
    if not isinstance(bus, ArticulatedBus):
        return [("body", place(bus.outline(), x, y, heading))]
    o = bus.outlines_at(x, y, heading, articulation)
    return [("front section body", o.front), ("rear section body", o.rear), ("bellows", o.bellows)]


def low_outlines(
    bus: Vehicle, x: float, y: float, heading: float, articulation: float = 0.0
) -> list[tuple[str, NDArray[np.float64]]]:
    """(part name, Cartesian outline) of the low parts that must stay in drivable space (see
    :func:`body_outlines`): the wheelbase; the two sections' low parts and the bellows."""
    if not isinstance(bus, ArticulatedBus):
        return [("wheelbase", place(bus.wheelbase_outline(), x, y, heading))]
    o = bus.outlines_at(x, y, heading, articulation)
    return [
        ("front section wheelbase", o.front_low),
        ("rear section wheelbase", o.rear_low),
        ("bellows", o.bellows),
    ]


def start_articulation(bus: Vehicle, start: StartState) -> float:
    """φ_0 [rad] of ``start``: the given articulation_angle, or the bus's default for the start
    curvature (:meth:`ArticulatedBus.default_articulation`); 0 for a rigid bus."""
    if not isinstance(bus, ArticulatedBus):
        return 0.0
    if start.articulation_angle is not None:
        return float(start.articulation_angle)
    return bus.default_articulation(start.curvature)


def band_polygon(
    reference: ReferencePath,
    from_s: float,
    to_s: float,
    right: float,
    left: float,
    *,
    step: float = BAND_STEP,
) -> Polygon:
    """The strip {γ(s) + e·n(s) : s ∈ [from_s, to_s], e ∈ [right, left]} as a polygon.

    from_s, to_s: stations along the reference [m], clamped to [−BAND_MARGIN, length + BAND_MARGIN]
    (beyond [0, length] the path continues straight); right < left: lateral offsets [m], left positive.
    The outline is sampled every ≤ ``step`` [m] of station, along ``right`` then back along ``left``.
    The result may be invalid (self-intersecting) where an offset passes the centre of curvature.
    """
    lo = max(from_s, -BAND_MARGIN)
    hi = min(to_s, reference.length + BAND_MARGIN)
    n = max(math.ceil((hi - lo) / step - 1e-9), 1)
    s = np.linspace(lo, hi, n + 1)
    r = reference.to_cartesian(s, np.full_like(s, right))
    lft = reference.to_cartesian(s, np.full_like(s, left))
    return Polygon(np.concatenate([r, lft[::-1]]))


# ---------------------------------------------------------------------- file schema (structure only)
Finite = Annotated[float, Field(allow_inf_nan=False)]
XY = Annotated[list[Finite], Field(min_length=2, max_length=2)]


class _Table(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False)


class _VehicleTable(_Table):
    preset: str | None = None
    kind: Literal["rigid", "articulated"] | None = None
    name: str | None = None
    wheelbase: Finite | None = None
    front_overhang: Finite | None = None
    rear_overhang: Finite | None = None
    width: Finite | None = None
    max_curvature: Finite | None = None
    max_curvature_rate: Finite | None = None
    joint_offset: Finite | None = None
    rear_wheelbase: Finite | None = None
    bellows: Finite | None = None
    max_articulation: Finite | None = None


class _ReferenceTable(_Table):
    points: Annotated[list[XY], Field(min_length=2)] | None = None
    file: Annotated[str, Field(min_length=1)] | None = None
    topic: str | None = None
    shape_id: str | None = None
    origin: XY | None = None
    smoothing: Finite | None = None
    spacing: Finite | None = None


class _StartTable(_Table):
    lateral_offset: Finite = 0.0
    heading_error: Finite = 0.0
    curvature: Finite = 0.0
    articulation_angle: Finite | None = None
    station: Finite = 0.0


class _BandTable(_Table):
    from_s: Finite = -BAND_MARGIN
    to_s: Finite = math.inf  # i.e. length + BAND_MARGIN after clamping
    right: Finite
    left: Finite


class _RegionTable(_Table):
    label: Literal["drivable", "sweepable", "obstacle"]
    polygon: list[XY] | None = None
    band: _BandTable | None = None
    name: str = ""
    side: Literal["left", "right"] | None = None


class _StopTable(_Table):
    kerb: Annotated[list[XY], Field(min_length=2)]
    side: Literal["right", "left"]
    marker: XY
    position_tolerance: Finite = 0.05
    doors: list[Finite] | None = None
    gap: XY = Field(default_factory=lambda: list(DEFAULT_GAP))
    heading_tolerance: Finite = DEFAULT_HEADING_TOLERANCE
    depart: bool = True


class _ScenarioFile(_Table):
    name: str | None = None
    description: str = ""
    vehicle: _VehicleTable = Field(default_factory=_VehicleTable)
    reference: _ReferenceTable
    start: _StartTable = Field(default_factory=_StartTable)
    planner: dict[str, Any] = Field(default_factory=dict)
    regions: list[_RegionTable] = Field(default_factory=list)
    stop: _StopTable | None = None


_TABLES: dict[tuple[str, ...], type[_Table]] = {
    (): _ScenarioFile,
    ("vehicle",): _VehicleTable,
    ("reference",): _ReferenceTable,
    ("start",): _StartTable,
    ("regions",): _RegionTable,
    ("regions", "band"): _BandTable,
    ("stop",): _StopTable,
}
_BUS_FIELDS = ("wheelbase", "front_overhang", "rear_overhang", "width", "max_curvature", "max_curvature_rate")
_ARTICULATED_FIELDS = (*_BUS_FIELDS, "joint_offset", "rear_wheelbase", "bellows", "max_articulation")
#: What a scenario must give for kind = "articulated" without a preset (the limits and the bellows
#: default to those of ``articulated-18m``).
_ARTICULATED_DIMENSIONS = (
    "front_overhang",
    "wheelbase",
    "joint_offset",
    "rear_wheelbase",
    "rear_overhang",
    "width",
)


def _field_path(loc: Sequence[int | str]) -> str:
    """('regions', 3, 'polygon') → 'regions[3].polygon'."""
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def _describe(value: Any) -> str:
    kind = {bool: "boolean", int: "integer", float: "number", str: "string", list: "array", dict: "table"}
    text = repr(value)
    if len(text) > 40:
        text = text[:37] + "..."
    return f"{text} ({kind.get(type(value), type(value).__name__)})"


def _explain(err: Mapping[str, Any]) -> str:
    """A pydantic error → a sentence in the vocabulary of the file format."""
    kind, loc = err["type"], err["loc"]
    if kind == "missing":
        return "required key is missing"
    if kind == "extra_forbidden":
        model = _TABLES.get(tuple(p for p in loc[:-1] if isinstance(p, str)))
        allowed = f"; allowed keys: {', '.join(model.model_fields)}" if model else ""
        return f"unknown key {loc[-1]!r}{allowed}"
    if kind in ("model_type", "dict_type"):
        return f"must be a table (a JSON object), got {_describe(err.get('input'))}"
    return f"{err['msg']}, got {_describe(err.get('input'))}"


def _schema_error(exc: ValidationError, file: str | None) -> ScenarioError:
    errors = exc.errors()
    first = errors[0]
    message = _explain(first)
    if len(errors) > 1:
        more = "".join(f"\n  {_field_path(e['loc'])}: {_explain(e)}" for e in errors[1:6])
        tail = f"\n  ... and {len(errors) - 6} more" if len(errors) > 6 else ""
        message += f" (and {len(errors) - 1} more problem(s):{more}{tail})"
    return ScenarioError(message, file=file, field=_field_path(first["loc"]) or None)


# ---------------------------------------------------------------------- reading text
def _read_text(path: Path, file: str) -> str:
    regular_file(path, "a scenario file", file)
    try:
        raw = path.read_bytes()
    except PermissionError:
        raise InputFileError(f"{file}: permission denied (cannot read the file)") from None
    except OSError as exc:
        raise InputFileError(f"{file}: cannot read the file: {exc.strerror or exc}") from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise ScenarioError(
            f"not UTF-8 text: byte 0x{raw[exc.start]:02x} at line {line} (offset {exc.start}); "
            "save the file as UTF-8",
            file=file,
        ) from None
    if not text.strip():
        raise ScenarioError("the file is empty; a scenario needs at least a [reference] table", file=file)
    return text


def _no_duplicates(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise ValueError(f"duplicate key {key!r}")
        out[key] = value
    return out


#: The largest integer magnitude a scenario field may hold (a float's range).
MAX_FLOAT_INTEGER = 10**MAX_INTEGER_DIGITS
#: The largest magnitude of a number in a scenario file: far beyond any coordinate of a local frame
#: [m] or any limit, near enough that areas and squared distances of them stay finite.
MAX_NUMBER = 1e9


#: The smallest door-position [m] and heading [rad] tolerance a stop may ask for.
STOP_TOLERANCE_FLOORS = {"position_tolerance": (1e-4, "m"), "heading_tolerance": (1e-5, "rad")}

#: A control character (C0, DEL, C1) other than the tab and the newline: printed raw, it would
#: move a terminal's cursor, recolour or hide what follows.
_CONTROL = re.compile("[\x00-\x08\x0b-\x1f\x7f-\x9f]")


def _check_text(text: str, where: tuple[str | int, ...], file: str) -> None:
    """Refuse a string that is not Unicode text (JSON's escapes can write a lone surrogate, which no
    file or terminal can print) or that holds a control character other than tab and newline (the
    commands print names and descriptions to the terminal)."""
    try:
        text.encode("utf-8")
    except UnicodeEncodeError as exc:
        raise ScenarioError(
            f"not Unicode text: a lone surrogate {text[exc.start]!r} at character {exc.start}",
            file=file,
            field=_field_path(where) or None,
        ) from None
    bad = _CONTROL.search(text)
    if bad is not None:
        raise ScenarioError(
            f"a control character {bad.group()!r} at character {bad.start()}; text may hold tabs and "
            "newlines but no other control character",
            file=file,
            field=_field_path(where) or None,
        )


def _beyond_a_frame(value: object) -> bool:
    """Whether ``value`` is a finite float, or an integer a float can hold, beyond MAX_NUMBER."""
    if isinstance(value, float):
        return math.isfinite(value) and abs(value) > MAX_NUMBER
    return (
        isinstance(value, int)
        and not isinstance(value, bool)
        and MAX_NUMBER < abs(value) <= MAX_FLOAT_INTEGER
    )


def _check_values(value: Any, where: tuple[str | int, ...], file: str) -> None:
    """Refuse, with its field path, a value of the parsed document that no field may hold: a number
    beyond :data:`MAX_NUMBER` in size, an integer no float can hold (TOML reads any size; JSON's are
    refused while parsing, :func:`busplan.core.input_files.parse_json`), a string that is not
    Unicode text, and JSON's null (a key left out takes its default; null would be read as that
    same default, hiding a mistake)."""
    if isinstance(value, dict):
        for key, item in value.items():
            _check_text(key, (*where, key), file)
            _check_values(item, (*where, key), file)
    elif isinstance(value, list):
        for i, item in enumerate(value):
            _check_values(item, (*where, i), file)
    elif value is None:
        raise ScenarioError(
            "null is not a value; leave the key out for its default",
            file=file,
            field=_field_path(where) or None,
        )
    elif isinstance(value, str):
        _check_text(value, where, file)
    elif _beyond_a_frame(value):
        raise ScenarioError(
            f"{value:g} is out of range: no scenario value exceeds {MAX_NUMBER:g} in size (coordinates are "
            "metres in a local frame)",
            file=file,
            field=_field_path(where) or None,
        )
    elif isinstance(value, int) and not isinstance(value, bool) and abs(value) > MAX_FLOAT_INTEGER:
        digits = len(str(abs(value)))
        raise ScenarioError(
            f"an integer of {digits} digits is out of range (at most {MAX_INTEGER_DIGITS})",
            file=file,
            field=_field_path(where) or None,
        )


def _parse_text(text: str, suffix: str, file: str) -> dict[str, Any]:
    if suffix == ".toml":
        try:
            doc = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ScenarioError(f"TOML syntax error: {exc}", file=file) from None
        except RecursionError:
            raise ScenarioError("TOML error: arrays or tables nested too deeply to read", file=file) from None
        except ValueError:  # Python's own limit on an integer literal's digits (4,300)
            raise ScenarioError(
                f"TOML error: an integer literal too long to read (at most {MAX_INTEGER_DIGITS} digits)",
                file=file,
            ) from None
        _check_values(doc, (), file)
        return doc
    try:
        data = parse_json(text, object_pairs_hook=_no_duplicates, constants=True)  # NaN: the schema names it
    except json.JSONDecodeError as exc:
        raise ScenarioError(
            f"JSON syntax error at line {exc.lineno}, column {exc.colno}: {exc.msg}", file=file
        ) from None
    except ValueError as exc:  # a duplicate key, NaN, a huge integer, too deep a nesting
        raise ScenarioError(f"JSON error: {exc}", file=file) from None
    if not isinstance(data, dict):
        raise ScenarioError(f"the top level must be a JSON object, got {_describe(data)}", file=file)
    _check_values(data, (), file)
    return data


def load_scenario(path: str | os.PathLike[str]) -> Scenario:
    """Read and validate a scenario file (``.toml`` or ``.json``, docs/scenario-format.md).

    Raises :class:`InputFileError` if the path is missing, a directory or unreadable, and
    :class:`ScenarioError` (message: ``file: field.path: what is wrong``) for anything invalid inside.
    """
    p = Path(path)
    file = str(path)
    suffix = p.suffix.lower()
    text = _read_text(p, file)
    if suffix not in (".toml", ".json"):
        raise ScenarioError(
            f"unsupported file type {p.suffix or '(none)'!r}: a scenario file ends in .toml or .json",
            file=file,
        )
    data = _parse_text(text, suffix, file)
    return scenario_from_dict(data, file=file, default_name=p.stem)


def scenario_from_dict(
    data: Mapping[str, Any], *, file: str | None = None, default_name: str = "scenario"
) -> Scenario:
    """Validate a parsed scenario document (the structure of the TOML/JSON file) into a :class:`Scenario`.

    file: named in error messages and stored as ``Scenario.source``; default_name: the scenario name
    when the document has none.
    """
    try:
        doc = _ScenarioFile.model_validate(data)
    except ValidationError as exc:
        raise _schema_error(exc, file) from None
    return _Builder(file).build(doc, default_name)


# ---------------------------------------------------------------------- meaning
_VALIDITY_AT = re.compile(r"\[\s*([-+0-9.eE]+)\s+([-+0-9.eE]+)\s*\]")


class _Builder:
    """Checks the meaning of a structurally valid document and builds the :class:`Scenario`."""

    def __init__(self, file: str | None) -> None:
        self.file = file

    def error(self, message: str, where: str | None) -> ScenarioError:
        return ScenarioError(message, file=self.file, field=where)

    def build(self, doc: _ScenarioFile, default_name: str) -> Scenario:
        bus = self.bus(doc.vehicle)
        reference, reference_info = self.reference(doc.reference)
        planner = self.planner(doc.planner)
        regions = tuple(self.region(r, i, reference) for i, r in enumerate(doc.regions))
        if not any(r.label == Label.DRIVABLE for r in regions):
            raise self.error(
                "no drivable region: the wheels have nowhere to go; "
                'add a [[regions]] with label = "drivable"',
                "regions",
            )
        start = StartState(**doc.start.model_dump())
        self.check_station(bus, reference, start)
        self.check_articulation(bus, start)
        self.check_start(bus, reference, start, regions)
        stop = self.stop(doc.stop, bus, reference, regions) if doc.stop is not None else None
        return Scenario(
            name=doc.name if doc.name is not None else default_name,
            bus=bus,
            reference=reference,
            regions=regions,
            start=start,
            description=doc.description,
            planner=planner,
            source=self.file,
            stop=stop,
            reference_info=reference_info,
        )

    def reference(self, r: _ReferenceTable) -> tuple[ReferencePath, ReferenceInfo]:
        o = r.origin
        spec = ReferenceSpec(
            r.points, r.file, r.topic, r.shape_id, None if o is None else (o[0], o[1]), r.smoothing, r.spacing
        )
        base = Path(self.file).parent if self.file else None
        try:
            return build_reference(spec, base)
        except ReferenceFieldError as exc:
            raise self.error(str(exc), exc.field) from None
        except (TraceError, InputFileError) as exc:
            raise self.error(str(exc), "reference.file") from None

    def bus(self, v: _VehicleTable) -> Vehicle:
        known = sorted([*PRESETS, *ARTICULATED_PRESETS])
        if v.preset is not None and v.preset not in known:
            raise self.error(
                f"unknown vehicle preset {v.preset!r}; known presets: {', '.join(known)}", "vehicle.preset"
            )
        articulated = v.kind == "articulated" or (v.kind is None and v.preset in ARTICULATED_PRESETS)
        if v.preset is not None and articulated != (v.preset in ARTICULATED_PRESETS):
            kind = "articulated" if v.preset in ARTICULATED_PRESETS else "rigid"
            raise self.error(
                f"kind = {v.kind!r} does not match preset {v.preset!r}, which is {kind}", "vehicle.kind"
            )
        names = _ARTICULATED_FIELDS if articulated else _BUS_FIELDS
        for key in set(_ARTICULATED_FIELDS) - set(names):
            if getattr(v, key) is not None:
                raise self.error(
                    f'{key} is a field of the articulated bus (kind = "articulated")', f"vehicle.{key}"
                )
        if articulated and v.preset is None:
            for key in _ARTICULATED_DIMENSIONS:
                if getattr(v, key) is None:
                    raise self.error(
                        'missing: kind = "articulated" without a preset needs every dimension ('
                        f'{", ".join(_ARTICULATED_DIMENSIONS)}), or a preset such as "articulated-18m"',
                        f"vehicle.{key}",
                    )
        cls: type[Bus] | type[ArticulatedBus] = ArticulatedBus if articulated else Bus
        preset = v.preset or ("articulated-18m" if articulated else "citybus-12m")
        overrides = {k: float(val) for k in names if (val := getattr(v, k)) is not None}
        for key, value in overrides.items():  # one at a time, so that the error names its field
            try:
                cls.preset(preset, **{key: value})
            except VehicleError as exc:
                raise self.error(str(exc), f"vehicle.{key}") from None
        try:
            bus = cls.preset(preset, **overrides)
        except VehicleError as exc:
            raise self.error(str(exc), "vehicle") from None
        return bus if v.name is None else dataclasses.replace(bus, name=v.name)

    def planner(self, table: dict[str, Any]) -> dict[str, Any]:
        for key, value in table.items():
            ok = isinstance(value, bool | int | str) or (isinstance(value, float) and math.isfinite(value))
            if not ok:
                raise self.error(
                    "a planner setting must be a finite number, a boolean or a string, "
                    f"got {_describe(value)}",
                    f"planner.{key}",
                )
        return dict(table)

    def region(self, r: _RegionTable, i: int, reference: ReferencePath) -> Region:
        where = f"regions[{i}]"
        if r.polygon is not None and r.band is not None:
            raise self.error("give either polygon or band, not both", where)
        if r.side is not None and r.label != Label.OBSTACLE:
            raise self.error(
                f"side is only allowed on obstacles; this region is {r.label!r}", f"{where}.side"
            )
        if r.polygon is not None:
            poly = self.polygon(np.asarray(r.polygon, dtype=float), f"{where}.polygon")
        elif r.band is not None:
            poly = self.band(r.band, reference, f"{where}.band")
        else:
            raise self.error("a region needs a polygon or a band (neither is given)", where)
        return Region(label=Label(r.label), polygon=poly, name=r.name, side=r.side)

    def polygon(self, xy: NDArray[np.float64], where: str, what: str = "polygon") -> Polygon:
        if len(xy) >= 2 and np.array_equal(xy[0], xy[-1]):
            xy = xy[:-1]  # an explicitly closed ring
        if len(xy) < 3:
            raise self.error(f"a {what} needs at least 3 vertices, got {len(xy)}", where)
        poly = Polygon(xy)
        scale = max(float(np.ptp(xy, axis=0).max()), 1.0)
        if shapely.MultiPoint(xy).convex_hull.area <= 1e-9 * scale * scale:
            raise self.error(f"{what} has zero area: its vertices are collinear or coincide", where)
        if not poly.is_valid:
            reason = shapely.is_valid_reason(poly)
            m = _VALIDITY_AT.search(reason)
            near = f" near ({float(m.group(1)):.1f}, {float(m.group(2)):.1f})" if m else ""
            if "Self-intersection" in reason:
                raise self.error(f"{what} self-intersects{near}; a region must be a simple polygon", where)
            raise self.error(f"invalid {what}{near}: {reason}", where)
        return orient(poly, 1.0)

    def band(self, b: _BandTable, reference: ReferencePath, where: str) -> Polygon:
        if not b.right < b.left:
            raise self.error(f"right ({b.right:g} m) must be below left ({b.left:g} m)", where)
        if not b.from_s < b.to_s:
            raise self.error(f"from_s ({b.from_s:g} m) must be below to_s ({b.to_s:g} m)", where)
        lo, hi = max(b.from_s, -BAND_MARGIN), min(b.to_s, reference.length + BAND_MARGIN)
        if not hi - lo > 1e-9:
            raise self.error(
                f"the band [{b.from_s:g}, {b.to_s:g}] m lies outside the stations "
                f"[{-BAND_MARGIN:g}, {reference.length + BAND_MARGIN:.1f}] m of the reference path",
                where,
            )
        s = np.linspace(lo, hi, max(math.ceil((hi - lo) / BAND_STEP), 1) + 1)
        kappa = reference.curvature(s)
        for name, offset in (("right", b.right), ("left", b.left)):
            reach = kappa * offset  # the offset curve folds where 1 − κ·e ≤ 0
            j = int(np.argmax(reach))
            if reach[j] >= 1.0:
                raise self.error(
                    f"offset {offset:g} m passes the centre of curvature (radius {1 / abs(kappa[j]):.2f} m "
                    f"at s = {s[j]:.2f} m), so the band would self-intersect",
                    f"{where}.{name}",
                )
        return self.polygon(
            np.asarray(band_polygon(reference, lo, hi, b.right, b.left).exterior.coords), where, "band"
        )

    def stop(
        self, t: _StopTable, bus: Vehicle, reference: ReferencePath, regions: tuple[Region, ...]
    ) -> Stop:
        kerb = np.asarray(t.kerb, dtype=float)
        if np.any(np.hypot(*np.diff(kerb, axis=0).T) <= 1e-9):
            raise self.error("two consecutive kerb points coincide", "stop.kerb")
        seg = np.diff(kerb, axis=0)
        a, b = seg[:-1], seg[1:]
        turn = np.abs(np.arctan2(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0], np.einsum("ij,ij->i", a, b)))
        if len(turn) and float(turn.max()) > KERB_MAX_TURN:
            k = int(np.argmax(turn))
            raise self.error(
                f"the kerb turns by {math.degrees(float(turn[k])):.1f}° at point {k + 1} "
                f"({kerb[k + 1, 0]:g}, {kerb[k + 1, 1]:g}); a platform edge turns by at most "
                f"{math.degrees(KERB_MAX_TURN):g}° at a point",
                "stop.kerb",
            )
        line = shapely.LineString(kerb)
        if not line.is_simple:
            raise self.error("the kerb crosses or overlaps itself", "stop.kerb")
        covered = shapely.union_all([r.polygon for r in regions]).buffer(MARKER_ON_KERB)
        if not line.intersects(covered):
            raise self.error("the kerb lies outside every region of the scenario", "stop.kerb")
        marker = shapely.Point(t.marker)
        off = float(line.distance(marker))
        if off > MARKER_ON_KERB:
            raise self.error(
                f"the marker ({t.marker[0]:g}, {t.marker[1]:g}) is {off:.3f} m from the kerb; it must lie on "
                f"it (within {MARKER_ON_KERB:g} m)",
                "stop.marker",
            )
        # the kerb in the direction of travel: along the reference at the marker
        s_m, e_m = reference.to_road(np.array([t.marker]))
        tangent = reference.tangent(s_m)[0]
        along = float(line.project(marker))
        ahead = np.asarray(line.interpolate(min(along + 0.5, line.length)).coords[0])
        behind = np.asarray(line.interpolate(max(along - 0.5, 0.0)).coords[0])
        if float(np.dot(ahead - behind, tangent)) < 0:
            kerb = kerb[::-1].copy()
        side_of = "left" if e_m[0] > 0 else "right"
        if side_of != t.side:
            raise self.error(
                f"the marker lies on the {side_of} of the reference (e_y = {e_m[0]:.2f} m), not the {t.side}",
                "stop.side",
            )
        for name, (least, unit) in STOP_TOLERANCE_FLOORS.items():
            v = getattr(t, name)
            if not v > 0:
                raise self.error(f"{name} must be > 0, got {v:g}", f"stop.{name}")
            if v < least:
                raise self.error(
                    f"{name} must be at least {least:g} {unit}, got {v:g}: below what a plan's docking "
                    "can be computed and measured to",
                    f"stop.{name}",
                )
        lo, hi = (float(v) for v in t.gap)
        if not 0.0 <= lo < hi:
            raise self.error(
                f"gap must be [low, high] with 0 ≤ low < high [m], got [{lo:g}, {hi:g}]", "stop.gap"
            )
        doors = tuple(float(d) for d in t.doors) if t.doors is not None else None
        if doors is not None and not doors:
            raise self.error("at least one door (the front door) is needed", "stop.doors")
        self.check_doors(doors if doors is not None else default_doors(bus), bus)
        marker_xy = (float(t.marker[0]), float(t.marker[1]))
        tol = float(t.position_tolerance)
        return Stop(kerb, t.side, marker_xy, doors, tol, (lo, hi), float(t.heading_tolerance), bool(t.depart))

    def check_doors(self, doors: tuple[float, ...], bus: Vehicle) -> None:
        for i, d in enumerate(doors):
            if not 0.0 < d < bus.length:
                raise self.error(
                    f"door {d:g} m behind the front bumper is outside the body (0 to {bus.length:.2f} m)",
                    f"stop.doors[{i}]",
                )

    def check_station(self, bus: Vehicle, reference: ReferencePath, start: StartState) -> None:
        if not 0.0 <= start.station <= reference.length:
            raise self.error(
                f"station {start.station:g} m is not on the reference (0 to {reference.length:.2f} m)",
                "start.station",
            )

    def check_articulation(self, bus: Vehicle, start: StartState) -> None:
        phi = start.articulation_angle
        if phi is None:
            return
        if not isinstance(bus, ArticulatedBus):
            raise self.error(
                "articulation_angle is for an articulated bus; this vehicle is rigid",
                "start.articulation_angle",
            )
        if abs(phi) > bus.max_articulation:
            raise self.error(
                f"articulation angle {phi:g} rad is outside the bus's limit ±{bus.max_articulation:g} rad",
                "start.articulation_angle",
            )

    def check_start(
        self, bus: Vehicle, reference: ReferencePath, start: StartState, regions: tuple[Region, ...]
    ) -> None:
        x, y, heading = start_pose(reference, start)
        space = labelled_space(regions)
        pose = f"rear axle at ({x:.2f}, {y:.2f}) m, heading {heading:.3f} rad"
        if isinstance(bus, ArticulatedBus):
            pose = f"middle axle at ({x:.2f}, {y:.2f}) m, heading {heading:.3f} rad"
        obstacle = "obstacle space (outside drivable ∪ sweepable)"
        phi = start_articulation(bus, start)
        for part, shape_xy, room, what in (
            *((p, xy, space.allowed, obstacle) for p, xy in body_outlines(bus, x, y, heading, phi)),
            *(
                (p, xy, space.drivable, "non-drivable space")
                for p, xy in low_outlines(bus, x, y, heading, phi)
            ),
        ):
            shape = Polygon(shape_xy)
            if not shape.within(room.buffer(START_TOLERANCE)):
                out = shape.difference(room)
                c = out.representative_point() if not out.is_empty else shape.centroid
                raise self.error(
                    f"the bus {part} at the start pose ({pose}) reaches {out.area:.3g} m² into {what}, "
                    f"near ({c.x:.2f}, {c.y:.2f}); move the start or extend the regions",
                    "start",
                )
