"""Where a scenario's reference path comes from: its points or a trace file, smoothed or not.

:func:`build_reference` turns a scenario's ``[reference]`` table into a :class:`ReferencePath` and a
:class:`ReferenceInfo` that says what was done: the file read (``reference.file``,
:mod:`busplan.world.traces`), the local frame of geographic input, and the smoothing
(``reference.smoothing``, :mod:`busplan.core.smoothing`) with its real maximum deviation. When the
points are refused as they are (a zig-zag, a sharp turn between points, repeated points), the
message says which ``smoothing`` would pass, checked by smoothing them with it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from busplan.core.errors import GeometryError
from busplan.core.geometry import ReferencePath
from busplan.world.traces import Trace, read_trace

FloatArray = NDArray[np.float64]


class ReferenceFieldError(ValueError):
    """A reference cannot be built; ``field`` names the key of ``[reference]`` at fault."""

    def __init__(self, message: str, field: str) -> None:
        super().__init__(message)
        self.field = field


@dataclass(frozen=True)
class ReferenceSpec:
    """The ``[reference]`` table: points (N×2 [m]) or file (a trace, with topic, shape_id and origin
    (lat, lon) [deg]); smoothing: the largest deviation allowed [m] (None: the path passes through
    the points); spacing: the smoothed path's knot and waypoint step [m] (None: the default)."""

    points: list[list[float]] | None = None
    file: str | None = None
    topic: str | None = None
    shape_id: str | None = None
    origin: tuple[float, float] | None = None
    smoothing: float | None = None
    spacing: float | None = None


@dataclass(frozen=True)
class ReferenceInfo:
    """What :func:`build_reference` did. input_points: how many points were given; trace: the file's
    trace (None for ``points``); smoothing, spacing: as used [m] (None: not smoothed);
    max_deviation: the largest distance from a given point to the path [m] (0 when not smoothed:
    the path passes through them); points: the given points."""

    input_points: int
    trace: Trace | None = None
    smoothing: float | None = None
    spacing: float | None = None
    max_deviation: float = 0.0
    #: the given points (N, 2) [m] (those of ``trace``, or the scenario's ``points``)
    points: FloatArray | None = field(default=None, repr=False, compare=False)

    def summary(self) -> str:
        """One line for ``busplan check``/``plan``: the source, the frame and the deviation."""
        parts = []
        t = self.trace
        if t is not None:
            what = {"csv": "CSV", "gtfs": "GTFS shape", "gpx": "GPX track", "rosbag2": "ROS 2 bag"}[t.kind]
            src = f"{what} {t.file}"
            if t.topic is not None:
                src += f", topic {t.topic} ({t.msgtype}), frame {t.frame_id or '(none)'}"
            parts.append(f"from {src}")
            if t.origin is not None:
                parts.append(
                    f"projected to a local transverse Mercator frame with origin lat {t.origin[0]:.9f}°, "
                    f"lon {t.origin[1]:.9f}° (x east, y north)"
                )
        if self.smoothing is not None:
            parts.append(
                f"smoothed {self.input_points} points within {self.smoothing:g} m "
                f"(spacing {self.spacing:g} m): max deviation {self.max_deviation:.4f} m"
            )
        return "; ".join(parts)

    def to_dict(self) -> dict[str, Any]:
        """The plan file's ``reference`` object (docs/plan-format.md)."""
        t = self.trace
        out: dict[str, Any] = {
            "input_points": self.input_points,
            "smoothing": self.smoothing,
            "spacing": self.spacing,
            "max_deviation": round(self.max_deviation, 6),
        }
        if t is not None:
            out["file"] = t.file
            out["kind"] = t.kind
            if t.origin is not None:
                out["origin"] = {"lat": t.origin[0], "lon": t.origin[1], "projection": t.projection}
            if t.topic is not None:
                out.update(topic=t.topic, msgtype=t.msgtype, frame_id=t.frame_id)
        return out


def build_reference(spec: ReferenceSpec, base: Path | None) -> tuple[ReferencePath, ReferenceInfo]:
    """The reference path of ``spec`` and what was done to get it; a relative ``file`` is read from
    ``base`` (the scenario file's folder; None: the working directory).

    Raises :class:`ReferenceFieldError` naming the key at fault, and lets the trace reader's
    :class:`busplan.core.errors.InputFileError` / :class:`busplan.world.traces.TraceError` through."""
    _check_keys(spec)
    trace: Trace | None = None
    if spec.file is not None:
        path = Path(spec.file)
        if not path.is_absolute() and base is not None:
            path = base / path
        trace = read_trace(path, topic=spec.topic, shape_id=spec.shape_id, origin=spec.origin, file=spec.file)
        points: FloatArray = trace.points
        where = "reference.file"
    else:
        assert spec.points is not None  # _check_keys
        points = np.asarray(spec.points, dtype=float)
        where = "reference.points"
    if spec.smoothing is None:
        try:
            path_ = ReferencePath.from_points(points)
        except GeometryError as exc:
            raise ReferenceFieldError(_with_suggestion(str(exc), points, None), where) from None
        return path_, ReferenceInfo(len(points), trace, points=points)
    # scipy is imported here, not when a scenario without smoothing is read (docs/design.md §9)
    from busplan.core.smoothing import DEFAULT_SPACING, smooth_trace, spacing_problem

    spacing = spec.spacing if spec.spacing is not None else DEFAULT_SPACING
    problem = spacing_problem(points, spacing) if np.isfinite(points).all() else None
    if problem:
        raise ReferenceFieldError(problem, "reference.spacing")
    try:
        smoothed = smooth_trace(points, spec.smoothing, spacing=spacing)
    except GeometryError as exc:
        raise ReferenceFieldError(
            _with_suggestion(str(exc), points, spec.smoothing), "reference.smoothing"
        ) from None
    info = ReferenceInfo(len(points), trace, spec.smoothing, spacing, smoothed.max_deviation, points)
    return smoothed.path, info


def _check_keys(spec: ReferenceSpec) -> None:
    if (spec.points is None) == (spec.file is None):
        raise ReferenceFieldError(
            "give either points (a list of [x, y]) or file (a trace: .csv, .gpx, .mcap, a rosbag2 folder)"
            + ("" if spec.points is None else ", not both"),
            "reference",
        )
    if spec.file is None:
        for key in ("topic", "shape_id", "origin"):
            if getattr(spec, key) is not None:
                raise ReferenceFieldError(
                    f"{key} belongs to a reference read from a file (reference.file)", f"reference.{key}"
                )
    if spec.smoothing is not None and not spec.smoothing > 0:
        raise ReferenceFieldError(
            f"must be a positive distance in metres, got {spec.smoothing!r}", "reference.smoothing"
        )
    if spec.spacing is not None:
        if spec.smoothing is None:
            raise ReferenceFieldError(
                "spacing is the step of a smoothed reference; set reference.smoothing too",
                "reference.spacing",
            )
        if not spec.spacing > 0:
            raise ReferenceFieldError(
                f"must be a positive distance in metres, got {spec.spacing!r}", "reference.spacing"
            )
    if spec.origin is not None:
        lat, lon = spec.origin
        if abs(lat) > 90 or abs(lon) > 180:
            raise ReferenceFieldError(
                f"[lat, lon] in degrees, |lat| ≤ 90 and |lon| ≤ 180, got [{lat:g}, {lon:g}]",
                "reference.origin",
            )


def _with_suggestion(message: str, points: FloatArray, smoothing: float | None) -> str:
    """``message`` with the smallest ``smoothing`` that passes (checked), when there is one."""
    from busplan.core.smoothing import suggest_smoothing

    if len(points) < 4 or not np.isfinite(points).all():
        return message
    value = suggest_smoothing(points, above=smoothing or 0.0)
    if value is None:
        return message
    verb = "raise reference.smoothing to" if smoothing is not None else "or set reference.smoothing ="
    return (
        f"{message}; {verb} {value:g} (m), which passes (the smoothed path stays within {value:g} m "
        "of every point)"
    )
