"""A plan as a ROS 2 bag: one MCAP file to open in Foxglove or RViz beside a recording.

:func:`write_plan_bag` writes, at one time stamp (the reference bag's first message for a reference
read from a bag, else the time of writing), in the frame of the reference (its bag's
``header.frame_id``, else ``map``), with ``rosbags`` (no ROS installation):

- ``/busplan/path``: ``nav_msgs/msg/Path``, the planned poses of the planning axle (the rear axle;
  an articulated bus's middle axle), z = 0, the heading as a rotation about z;
- ``/busplan/reference``: ``nav_msgs/msg/Path``, the reference path every 0.5 m;
- ``/busplan/envelope``: ``visualization_msgs/msg/MarkerArray`` in namespace ``busplan``: the body
  envelope filled (id 0, ``TRIANGLE_LIST``, its constrained Delaunay triangles) and outlined (ids
  from 100, one ``LINE_STRIP`` per ring), and the tyre envelope outlined (ids from 200)
  (:mod:`busplan.io.envelopes`).

The file is MCAP with the ROS 2 message definitions embedded (``ros2msg`` schemas, CDR messages);
it is written to a temporary folder next to the target and renamed, so an interrupted run leaves no
half file.
"""

from __future__ import annotations

import math
import shutil
import tempfile
import time
from pathlib import Path
from typing import IO, Any

import numpy as np
import shapely
from numpy.typing import NDArray

from busplan.core.errors import InputFileError
from busplan.io.envelopes import envelopes
from busplan.io.files import atomic_write, check_writable
from busplan.world.scenario import Scenario

FloatArray = NDArray[np.float64]

PATH_TOPIC = "/busplan/path"
REFERENCE_TOPIC = "/busplan/reference"
ENVELOPE_TOPIC = "/busplan/envelope"
#: Spacing of the reference path's poses [m].
REFERENCE_SPACING = 0.5
#: Colours (r, g, b, a) of the markers.
BODY_FILL = (0.95, 0.55, 0.2, 0.35)
BODY_LINE = (0.85, 0.35, 0.1, 1.0)
TYRE_LINE = (0.2, 0.3, 0.8, 1.0)
#: Line width of the outlines [m].
LINE_WIDTH = 0.05


def write_plan_bag(path: str | Path, scenario: Scenario, plan: dict[str, Any]) -> Path:
    """Write ``plan`` (a plan file's content, busplan-plan/1) over ``scenario`` to ``path`` (.mcap)
    (module docstring). Raises :class:`InputFileError` for a path that does not end in ``.mcap`` or
    cannot be written."""
    out = Path(path)
    if out.suffix.lower() != ".mcap":
        raise InputFileError(f"{out}: a plan bag is one MCAP file; the name must end in .mcap")
    directory = check_writable(out)
    try:
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.typesys import Stores, get_typestore
    except ImportError:  # pragma: no cover - the lock installs it
        raise InputFileError("writing a ROS 2 bag needs rosbags: pip install 'busplan[traces]'") from None
    store = get_typestore(Stores.ROS2_HUMBLE)
    trace = scenario.reference_info.trace if scenario.reference_info is not None else None
    frame = (trace.frame_id if trace is not None else None) or "map"
    stamp_ns = trace.start_ns if trace is not None and trace.start_ns is not None else time.time_ns()
    msgs = _Messages(store, frame, stamp_ns)
    p = plan["path"]
    x, y, h = (np.asarray(p[k], dtype=float) for k in ("x", "y", "heading"))
    phi = np.asarray(p["articulation_angle"], dtype=float) if p.get("articulation_angle") else None
    ref = scenario.reference
    s_ref = np.linspace(0.0, ref.length, max(math.ceil(ref.length / REFERENCE_SPACING), 1) + 1)
    r_xy = ref.position(s_ref)
    env = envelopes(scenario, x, y, h, phi)
    topics = [
        (PATH_TOPIC, "nav_msgs/msg/Path", msgs.path(x, y, h)),
        (REFERENCE_TOPIC, "nav_msgs/msg/Path", msgs.path(r_xy[:, 0], r_xy[:, 1], ref.heading(s_ref))),
        (ENVELOPE_TOPIC, "visualization_msgs/msg/MarkerArray", msgs.markers(env.body, env.tyre)),
    ]
    with tempfile.TemporaryDirectory(prefix=f".{out.name}.", dir=directory) as tmp:
        folder = Path(tmp) / "bag"
        try:
            with Writer(folder, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
                for topic, msgtype, msg in topics:
                    conn = writer.add_connection(topic, msgtype, typestore=store)
                    writer.write(conn, stamp_ns, store.serialize_cdr(msg, msgtype))
        except OSError as exc:
            raise InputFileError(f"{out}: cannot write the bag: {exc.strerror or exc}") from None
        written = folder / "bag.mcap"

        def copy(fh: IO[bytes]) -> None:
            with written.open("rb") as src:
                shutil.copyfileobj(src, fh)

        atomic_write(out, copy)
    return out


class _Messages:
    """Builds the bag's messages with the typestore's classes."""

    def __init__(self, store: Any, frame: str, stamp_ns: int) -> None:
        self.t = store.types
        self.frame = frame
        self.stamp = self.t["builtin_interfaces/msg/Time"](sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9)

    def header(self) -> Any:
        return self.t["std_msgs/msg/Header"](stamp=self.stamp, frame_id=self.frame)

    def point(self, x: float, y: float) -> Any:
        return self.t["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=0.0)

    def pose(self, x: float, y: float, heading: float) -> Any:
        q = self.t["geometry_msgs/msg/Quaternion"](
            x=0.0, y=0.0, z=math.sin(0.5 * heading), w=math.cos(0.5 * heading)
        )
        return self.t["geometry_msgs/msg/Pose"](position=self.point(x, y), orientation=q)

    def path(self, x: FloatArray, y: FloatArray, heading: FloatArray) -> Any:
        stamped = self.t["geometry_msgs/msg/PoseStamped"]
        poses = [
            stamped(header=self.header(), pose=self.pose(a, b, c))
            for a, b, c in zip(x, y, heading, strict=True)
        ]
        return self.t["nav_msgs/msg/Path"](header=self.header(), poses=poses)

    def marker(
        self, ident: int, kind: int, points: list[Any], colour: tuple[float, ...], width: float
    ) -> Any:
        t = self.t
        return t["visualization_msgs/msg/Marker"](
            header=self.header(),
            ns="busplan",
            id=ident,
            type=kind,
            action=0,
            pose=self.pose(0.0, 0.0, 0.0),
            scale=t["geometry_msgs/msg/Vector3"](x=width, y=width, z=width),
            color=t["std_msgs/msg/ColorRGBA"](r=colour[0], g=colour[1], b=colour[2], a=colour[3]),
            lifetime=t["builtin_interfaces/msg/Duration"](sec=0, nanosec=0),
            frame_locked=False,
            points=points,
            colors=[],
            texture_resource="",
            texture=t["sensor_msgs/msg/CompressedImage"](
                header=self.header(), format="", data=np.zeros(0, dtype=np.uint8)
            ),
            uv_coordinates=[],
            text="",
            mesh_resource="",
            mesh_file=t["visualization_msgs/msg/MeshFile"](filename="", data=np.zeros(0, dtype=np.uint8)),
            mesh_use_embedded_materials=False,
        )

    def markers(self, body: Any, tyre: Any) -> Any:
        marker_type = self.t["visualization_msgs/msg/Marker"]
        out = []
        triangles = (
            shapely.get_parts(shapely.constrained_delaunay_triangles(body)) if not body.is_empty else []
        )
        corners = [self.point(cx, cy) for tri in triangles for cx, cy in np.asarray(tri.exterior.coords)[:3]]
        out.append(self.marker(0, marker_type.TRIANGLE_LIST, corners, BODY_FILL, 1.0))
        for base, geom, colour in ((100, body, BODY_LINE), (200, tyre, TYRE_LINE)):
            for k, ring in enumerate(_rings(geom)):
                pts = [self.point(cx, cy) for cx, cy in ring]
                out.append(self.marker(base + k, marker_type.LINE_STRIP, pts, colour, LINE_WIDTH))
        return self.t["visualization_msgs/msg/MarkerArray"](markers=out)


def _rings(geom: Any) -> list[FloatArray]:
    """Every exterior and interior ring of a (multi)polygon, as (k, 2) arrays [m]."""
    rings: list[FloatArray] = []
    for part in shapely.get_parts(geom):
        if part.geom_type == "Polygon" and not part.is_empty:
            rings.extend(np.asarray(r.coords) for r in (part.exterior, *part.interiors))
    return rings
