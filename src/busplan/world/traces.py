"""Recorded traces as reference points: CSV, GTFS shapes, GPX and ROS 2 bags.

A trace file gives the reference's points in driving order (docs/traces.md):

- ``.csv`` (a header row; comma-separated, or by semicolons or tabs when the header has no comma):
  columns ``x, y`` in metres, used as they are; or
  ``lat, lon`` (also ``latitude, longitude``) in degrees (WGS84), projected; or a GTFS
  ``shapes.txt`` (columns ``shape_id, shape_pt_lat, shape_pt_lon, shape_pt_sequence``, any
  extension, or inside a GTFS feed's ``.zip``), one shape chosen by ``shape_id`` and ordered by
  its sequence;
- ``.gpx``: the track points (``trkpt``) of every track and segment in document order, or the
  route points (``rtept``) of a file with no track, projected;
- a ROS 2 bag: a rosbag2 folder (``metadata.yaml`` and its storage files; the folder or its
  ``metadata.yaml`` may be named), or a single ``.mcap`` or
  ``.db3`` file, read with ``rosbags`` (no ROS installation). The topic (``topic``, needed when the
  bag has more than one usable topic) is a ``nav_msgs/msg/Odometry`` or
  ``geometry_msgs/msg/PoseStamped`` (one point per message, in time order) or a ``nav_msgs/msg/Path``
  (the poses of its last message). Positions are used as they are: the scenario is in the bag's
  frame (``header.frame_id``).

Latitude and longitude are projected to a local metric frame: a transverse Mercator on WGS84 with
its origin (x = y = 0, the x axis east, the y axis north) at ``origin`` (lat, lon) [deg], by
default the trace's first point (:func:`local_frame`). Within 10 km of the origin its scale differs
from 1 by less than 1.3e-6.
"""

from __future__ import annotations

import csv
import io
import math
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from busplan.core.errors import BusplanError, InputFileError
from busplan.core.input_files import regular_file

FloatArray = NDArray[np.float64]

#: Message types a bag's reference topic may have, and how each gives its points.
POSE_TYPES = ("nav_msgs/msg/Odometry", "geometry_msgs/msg/PoseStamped", "nav_msgs/msg/Path")
#: Suffixes read as CSV text (GTFS ships ``shapes.txt``).
CSV_SUFFIXES = (".csv", ".txt")
BAG_SUFFIXES = (".mcap", ".db3")


class TraceError(BusplanError, ValueError):
    """A trace file cannot be read as reference points; the message names the file and the problem."""


@dataclass(frozen=True)
class Trace:
    """Points read from a trace file.

    points: (N, 2) [m] in the scenario's frame; file: the path as given; kind: ``csv``, ``gtfs``,
    ``gpx`` or ``rosbag2``; origin: (lat, lon) [deg] of the local frame for geographic input, else
    None; projection: the PROJ definition of that frame; topic, frame_id, msgtype: of a bag's topic;
    start_ns: a bag message's time stamp [ns] (the first used), else None; path: the path read."""

    points: FloatArray
    file: str
    kind: str
    origin: tuple[float, float] | None = None
    projection: str | None = None
    topic: str | None = None
    frame_id: str | None = None
    msgtype: str | None = None
    start_ns: int | None = None
    #: the path read (``file`` resolved against the scenario's folder)
    path: str = ""


def local_frame(origin: tuple[float, float]) -> str:
    """The PROJ definition of the local metric frame at ``origin`` (lat, lon) [deg]."""
    lat, lon = origin
    return f"+proj=tmerc +lat_0={lat!r} +lon_0={lon!r} +k=1 +x_0=0 +y_0=0 +ellps=WGS84 +units=m +no_defs"


def project(lat_lon: FloatArray, origin: tuple[float, float]) -> FloatArray:
    """(N, 2) latitude, longitude [deg] → (N, 2) x east, y north [m] in :func:`local_frame`."""
    transformer = _transformer(origin)
    x, y = transformer.transform(lat_lon[:, 1], lat_lon[:, 0])
    return np.column_stack([x, y]).astype(float)


def unproject(xy: FloatArray, origin: tuple[float, float]) -> FloatArray:
    """The inverse of :func:`project`: (N, 2) x, y [m] → (N, 2) latitude, longitude [deg]."""
    from pyproj.enums import TransformDirection

    lon, lat = _transformer(origin).transform(xy[:, 0], xy[:, 1], direction=TransformDirection.INVERSE)
    return np.column_stack([lat, lon]).astype(float)


def _transformer(origin: tuple[float, float]) -> Any:
    try:
        from pyproj import CRS, Transformer
    except ImportError:  # pragma: no cover - the lock installs it
        raise InputFileError(
            "reading latitude/longitude needs pyproj: pip install 'busplan[traces]'"
        ) from None
    return Transformer.from_crs(CRS.from_epsg(4326), CRS.from_proj4(local_frame(origin)), always_xy=True)


def read_trace(
    path: str | Path,
    *,
    topic: str | None = None,
    shape_id: str | None = None,
    origin: tuple[float, float] | None = None,
    file: str | None = None,
) -> Trace:
    """Read the reference points of a trace file (module docstring).

    topic: a bag's topic; shape_id: a GTFS shape; origin: (lat, lon) [deg] of the local frame for
    geographic input (default: the first point); file: the name used in messages (default ``path``).

    Raises :class:`InputFileError` for a missing or unreadable path and :class:`TraceError` for
    content that is not a trace (message: ``file: what is wrong``).
    """
    p = Path(path)
    name = file if file is not None else str(path)
    if not p.exists():
        raise InputFileError(f"{name}: no such file or directory")
    if p.name == "metadata.yaml" and p.is_file():  # a rosbag2 folder named by its metadata file
        p = p.parent
    if not p.is_dir():  # a rosbag2 folder is the one directory a trace may be
        regular_file(p, "a trace file", name)
    suffix = p.suffix.lower()
    if p.is_dir() or suffix in BAG_SUFFIXES:
        trace = _read_bag(p, name, topic)
    elif suffix in CSV_SUFFIXES:
        trace = _read_csv(_text(p, name), name, shape_id, origin)
    elif suffix == ".zip":
        trace = _read_csv(_feed_shapes(p, name), f"{name} (shapes.txt)", shape_id, origin)
    elif suffix == ".gpx":
        trace = _read_gpx(p, name, origin)
    else:
        raise TraceError(
            f"{name}: unsupported trace type {p.suffix or '(none)'!r}; a trace is a .csv (or GTFS "
            "shapes.txt, or a GTFS feed .zip), a .gpx, a .mcap or .db3 file, or a rosbag2 folder"
        )
    if topic is not None and trace.kind != "rosbag2":
        raise TraceError(f"{name}: topic {topic!r} is given, but the file is not a ROS 2 bag")
    if shape_id is not None and trace.kind != "gtfs":
        raise TraceError(f"{name}: shape_id {shape_id!r} is given, but the file is not a GTFS shapes.txt")
    trace = replace(trace, path=str(p))
    if len(trace.points) < 2:
        raise TraceError(f"{name}: {len(trace.points)} point(s); a reference needs at least 2")
    bad = ~np.isfinite(trace.points).all(axis=1)
    if bad.any():
        raise TraceError(f"{name}: point {int(np.argmax(bad))} is not finite")
    return trace


# ---------------------------------------------------------------------- text formats
def _text(p: Path, name: str) -> str:
    try:
        return p.read_bytes().decode("utf-8-sig")
    except UnicodeDecodeError:
        raise TraceError(f"{name}: not UTF-8 text") from None
    except OSError as exc:
        raise InputFileError(f"{name}: cannot read the file: {exc.strerror or exc}") from None


def _number(text: str, name: str, where: str) -> float:
    try:
        v = float(text)
    except (TypeError, ValueError):
        raise TraceError(f"{name}: {where}: {text!r} is not a number") from None
    if not math.isfinite(v):
        raise TraceError(f"{name}: {where}: {text!r} is not a finite number")
    return v


def _feed_shapes(p: Path, name: str) -> str:
    """The text of ``shapes.txt`` in a GTFS feed (a zip archive; at its top or in one folder)."""
    try:
        with zipfile.ZipFile(p) as feed:
            found = sorted((n for n in feed.namelist() if n.rsplit("/", 1)[-1] == "shapes.txt"), key=len)
            if not found:
                raise TraceError(f"{name}: the GTFS feed has no shapes.txt (it is optional in GTFS)")
            raw = feed.read(found[0])
    except zipfile.BadZipFile:
        raise TraceError(f"{name}: not a zip archive (a GTFS feed is one)") from None
    except OSError as exc:
        raise InputFileError(f"{name}: cannot read the file: {exc.strerror or exc}") from None
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise TraceError(f"{name}: shapes.txt is not UTF-8 text") from None


def _read_csv(text: str, name: str, shape_id: str | None, origin: tuple[float, float] | None) -> Trace:
    first = text.lstrip().split("\n", 1)[0]
    # a comma unless the header row has none and one of ; or a tab (spreadsheets in many locales)
    delimiter = next((d for d in (",", ";", "\t") if d in first), ",")
    rows = list(csv.reader(io.StringIO(text), delimiter=delimiter))
    rows = [r for r in rows if any(c.strip() for c in r)]
    if not rows:
        raise TraceError(f"{name}: the file is empty; a trace CSV has a header row (x,y or lat,lon)")
    header = [c.strip().lower() for c in rows[0]]
    col = {c: i for i, c in enumerate(header)}
    body = rows[1:]

    def column(key: str) -> list[float]:
        j = col[key]
        out = []
        for line, r in enumerate(body, start=2):
            if j >= len(r):
                raise TraceError(f"{name}: line {line}: no value in column {key!r}")
            out.append(_number(r[j].strip(), name, f"line {line}, column {key!r}"))
        return out

    if {"shape_pt_lat", "shape_pt_lon"} <= col.keys():
        return _gtfs_shape(name, body, col, shape_id, origin, column)
    if {"x", "y"} <= col.keys():
        if origin is not None:
            raise TraceError(f"{name}: origin is given, but the columns x, y are metres already")
        return Trace(np.column_stack([column("x"), column("y")]), name, "csv")
    for lat_key, lon_key in (("lat", "lon"), ("latitude", "longitude")):
        if {lat_key, lon_key} <= col.keys():
            ll = np.column_stack([column(lat_key), column(lon_key)])
            return _geographic(ll, name, "csv", origin)
    raise TraceError(
        f"{name}: the header {rows[0]!r} has no columns x, y (metres), lat, lon (degrees) or "
        "shape_pt_lat, shape_pt_lon (GTFS)"
    )


def _gtfs_shape(
    name: str,
    body: list[list[str]],
    col: dict[str, int],
    shape_id: str | None,
    origin: tuple[float, float] | None,
    column: Any,
) -> Trace:
    if "shape_id" not in col:
        raise TraceError(f"{name}: a GTFS shapes file needs a shape_id column")
    ids = [r[col["shape_id"]].strip() if col["shape_id"] < len(r) else "" for r in body]
    known = list(dict.fromkeys(ids))
    if shape_id is None:
        if len(known) != 1:
            raise TraceError(
                f"{name}: {len(known)} shapes; choose one with reference.shape_id "
                f"(e.g. {', '.join(repr(k) for k in known[:5])})"
            )
        shape_id = known[0]
    if shape_id not in known:
        raise TraceError(f"{name}: no shape {shape_id!r}; the shapes are {', '.join(known[:10])}")
    lat, lon = np.asarray(column("shape_pt_lat")), np.asarray(column("shape_pt_lon"))
    mine = np.asarray([i == shape_id for i in ids])
    if "shape_pt_sequence" in col:
        order = np.argsort(np.asarray(column("shape_pt_sequence"))[mine], kind="stable")
    else:
        order = np.arange(int(mine.sum()))
    ll = np.column_stack([lat[mine][order], lon[mine][order]])
    return _geographic(ll, name, "gtfs", origin)


def _read_gpx(p: Path, name: str, origin: tuple[float, float] | None) -> Trace:
    try:
        root = ET.fromstring(_text(p, name))
    except ET.ParseError as exc:
        raise TraceError(f"{name}: not a GPX file: XML error {exc}") from None
    if root.tag.rsplit("}", 1)[-1] != "gpx":
        raise TraceError(f"{name}: not a GPX file: the root element is <{root.tag}>, not <gpx>")
    points = [e for e in root.iter() if e.tag.rsplit("}", 1)[-1] == "trkpt"]
    if not points:
        points = [e for e in root.iter() if e.tag.rsplit("}", 1)[-1] == "rtept"]
    if not points:
        raise TraceError(f"{name}: the GPX file has no track points (trkpt) or route points (rtept)")
    ll = np.empty((len(points), 2))
    for i, e in enumerate(points):
        for j, key in enumerate(("lat", "lon")):
            if key not in e.attrib:
                raise TraceError(f"{name}: point {i} has no {key} attribute")
            ll[i, j] = _number(e.attrib[key], name, f"point {i}, {key}")
    return _geographic(ll, name, "gpx", origin)


def _geographic(ll: FloatArray, name: str, kind: str, origin: tuple[float, float] | None) -> Trace:
    if len(ll) == 0:
        raise TraceError(f"{name}: no points")
    bad = (np.abs(ll[:, 0]) > 90.0) | (np.abs(ll[:, 1]) > 180.0)
    if bad.any():
        i = int(np.argmax(bad))
        raise TraceError(
            f"{name}: point {i}: latitude {ll[i, 0]:g}, longitude {ll[i, 1]:g} is not on the Earth "
            "(|lat| ≤ 90°, |lon| ≤ 180°)"
        )
    o = origin if origin is not None else (float(ll[0, 0]), float(ll[0, 1]))
    return Trace(project(ll, o), name, kind, origin=o, projection=local_frame(o))


# ---------------------------------------------------------------------- ROS 2 bags
def _read_bag(p: Path, name: str, topic: str | None) -> Trace:
    try:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore
    except ImportError:  # pragma: no cover - the lock installs it
        raise InputFileError(
            f"{name}: reading ROS 2 bags needs rosbags: pip install 'busplan[traces]'"
        ) from None
    if p.is_dir() and not (p / "metadata.yaml").exists():
        raise TraceError(f"{name}: a folder, but not a rosbag2 folder (it has no metadata.yaml)")
    try:
        with AnyReader([p], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
            usable = {c.topic: c.msgtype for c in reader.connections if c.msgtype in POSE_TYPES}
            if topic is None:
                if len(usable) != 1:
                    listing = ", ".join(f"{t} ({m})" for t, m in sorted(usable.items())) or "none"
                    raise TraceError(
                        f"{name}: choose the topic with reference.topic; the bag's topics of "
                        f"{', '.join(POSE_TYPES)} are: {listing}"
                    )
                topic = next(iter(usable))
            every = {c.topic: c.msgtype for c in reader.connections}
            if topic not in every:
                raise TraceError(
                    f"{name}: no topic {topic!r}; the bag has {', '.join(sorted(every)) or 'none'}"
                )
            if topic not in usable:
                raise TraceError(
                    f"{name}: topic {topic!r} is a {every[topic]}, not one of {', '.join(POSE_TYPES)}"
                )
            connections = [c for c in reader.connections if c.topic == topic]
            msgtype = usable[topic]
            xy: list[tuple[float, float]] = []
            frame: str | None = None
            start: int | None = None
            for connection, stamp, raw in reader.messages(connections=connections):
                msg: Any = reader.deserialize(raw, connection.msgtype)
                if msgtype == "nav_msgs/msg/Path":
                    xy = [(q.pose.position.x, q.pose.position.y) for q in msg.poses]
                    frame, start = msg.header.frame_id, stamp
                    continue
                pos = msg.pose.pose.position if msgtype == "nav_msgs/msg/Odometry" else msg.pose.position
                xy.append((pos.x, pos.y))
                if start is None:
                    frame, start = msg.header.frame_id, stamp
    except BusplanError:
        raise
    except Exception as exc:  # a damaged bag fails anywhere inside the reader (struct, IndexError...)
        raise TraceError(f"{name}: cannot read the bag ({type(exc).__name__}): {exc}") from None
    if not xy:
        raise TraceError(f"{name}: topic {topic!r} has no positions")
    points = np.asarray(xy, dtype=float).reshape(-1, 2)
    return Trace(
        points, name, "rosbag2", topic=topic, frame_id=frame or None, msgtype=msgtype, start_ns=start
    )
