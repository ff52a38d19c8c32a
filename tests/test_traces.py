"""Recorded traces as references: smoothing within a stated tolerance (against exact geometry with
shapely and the true curvature of a known centreline), trace files (CSV, GTFS, GPX through the
projection, ROS 2 bags written with rosbags), refusals that suggest a smoothing that passes, the
``import-trace`` skeleton and plans written as bags (read back with rosbags)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import shapely
from typer.testing import CliRunner

pytest.importorskip("pyproj")
pytest.importorskip("rosbags")

import busplan
from busplan.cli.app import app
from busplan.core.errors import GeometryError
from busplan.core.smoothing import smooth_trace
from busplan.world.scenario import ScenarioError, body_outlines, load_scenario, scenario_from_dict
from busplan.world.traces import TraceError, local_frame, read_trace, unproject

runner = CliRunner()
ORIGIN = (59.3293, 18.0686)  # Stockholm


def centreline(ds: float = 0.01) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(points (N, 2) [m], stations (N,) [m], curvature (N,) [1/m]) of a 150 m road: a straight, a
    clothoid into a 25 m left arc, the arc, a clothoid out, a straight, a clothoid into a 40 m right
    arc. Integrated with the midpoint rule on the closed-form heading (error far below 1e-6 m)."""
    pieces = [
        (25.0, 0.0, 0.0),
        (20.0, 0.0, 1 / 25),
        (30.0, 1 / 25, 1 / 25),
        (20.0, 1 / 25, 0.0),
        (20.0, 0.0, 0.0),
        (15.0, 0.0, -1 / 40),
        (20.0, -1 / 40, -1 / 40),
    ]
    s_all, k_all = [], []
    s0 = 0.0
    for length, k0, k1 in pieces:
        n = round(length / ds)
        s = s0 + ds * np.arange(n)
        s_all.append(s)
        k_all.append(k0 + (k1 - k0) * (s - s0) / length)
        s0 += length
    s = np.concatenate(s_all)
    kappa = np.concatenate(k_all)
    # heading: the integral of the piecewise linear curvature, exactly (trapezoid on a linear κ)
    psi = np.concatenate([[0.0], np.cumsum(0.5 * (kappa[1:] + kappa[:-1]) * ds)])
    mid = psi[:-1] + 0.5 * np.diff(psi)
    x = np.concatenate([[0.0], np.cumsum(np.cos(mid) * ds)])
    y = np.concatenate([[0.0], np.cumsum(np.sin(mid) * ds)])
    return np.column_stack([x, y]), s, kappa


def dense_line(path: busplan.ReferencePath, step: float = 0.02) -> shapely.LineString:
    s = np.linspace(0.0, path.length, math.ceil(path.length / step) + 1)
    return shapely.LineString(path.position(s))


# ---------------------------------------------------------------------- smoothing
@pytest.mark.parametrize(("noise", "tolerance"), [("uniform", 0.05), ("gauss", 0.08), ("none", 0.02)])
def test_smoothed_centreline_stays_within_tolerance_and_keeps_the_true_curvature(
    noise: str, tolerance: float
) -> None:
    truth, s_true, k_true = centreline(0.02)
    rng = np.random.default_rng(7)
    if noise == "uniform":
        pts = truth + rng.uniform(-0.02, 0.02, truth.shape)
    elif noise == "gauss":
        pts = truth + np.clip(rng.normal(0.0, 0.01, truth.shape), -0.035, 0.035)
    else:
        pts = truth.copy()
    got = smooth_trace(pts, tolerance)
    # within the tolerance of every point, by exact geometry (a 2 cm polyline of the path: its chord
    # error is below 2e-6 m at these curvatures)
    dist = shapely.distance(shapely.points(pts), dense_line(got.path))
    assert dist.max() <= tolerance + 1e-5
    assert got.max_deviation == pytest.approx(dist.max(), abs=1e-4)
    # the curvature at the foot of each true point, away from the ends, within 0.005 1/m
    inside = (s_true > 5.0) & (s_true < s_true[-1] - 5.0)
    s_foot, _ = got.path.to_road(truth[inside])
    err = np.abs(got.path.curvature(s_foot) - k_true[inside])
    assert err.max() < 0.005, f"curvature error {err.max():.4f} 1/m"


def test_smoothing_a_straight_gives_a_straight() -> None:
    """The smoothest curve within the tolerance of noise smaller than it is the straight line."""
    n = 20_000
    rng = np.random.default_rng(1)
    pts = np.column_stack([0.01 * np.arange(n), np.zeros(n)]) + rng.uniform(-0.02, 0.02, (n, 2))
    got = smooth_trace(pts, 0.05)
    s = np.linspace(0.0, got.path.length, 2001)
    assert np.abs(got.path.curvature(s)).max() < 1e-4
    assert got.max_deviation <= 0.05


def test_a_recording_that_stands_still_and_noise_along_the_track_are_smoothed() -> None:
    """Two false refusals once: a noiseless straight with a stop in it (200 points at one spot, the
    parameter then spread them along the track), and noise along the track as large as across it
    (±2 cm each way within 3 cm: only the distance across the curve counts)."""
    x = np.arange(0.0, 60.0, 1.0)
    still = np.column_stack([x, np.zeros_like(x)])
    still = np.insert(still, 30, np.repeat(still[30:31], 200, axis=0), axis=0)
    got = smooth_trace(still, 0.01)
    assert got.max_deviation <= 0.01 and np.abs(got.path.curvature(np.linspace(0, 59, 500))).max() < 1e-3
    n = 6_000
    rng = np.random.default_rng(4)
    noisy = np.column_stack([0.01 * np.arange(n), np.zeros(n)]) + rng.uniform(-0.02, 0.02, (n, 2))
    got = smooth_trace(noisy, 0.03)
    dist = shapely.distance(shapely.points(noisy), dense_line(got.path))
    assert dist.max() <= 0.03 + 1e-5


def test_smoothing_tighter_than_the_noise_is_refused_naming_the_scatter() -> None:
    truth, _, _ = centreline(0.02)
    pts = truth + np.random.default_rng(3).uniform(-0.05, 0.05, truth.shape)
    with pytest.raises(GeometryError, match="scatter by"):
        smooth_trace(pts, 0.01)


@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [
        ({"tolerance": 0.0}, "positive distance"),
        ({"tolerance": 0.05, "spacing": -1.0}, "spacing"),
        ({"tolerance": math.nan}, "positive distance"),
    ],
)
def test_smoothing_arguments_are_checked(kwargs: dict[str, float], needle: str) -> None:
    truth, _, _ = centreline(0.5)
    with pytest.raises(GeometryError, match=needle):
        smooth_trace(truth, **kwargs)


# ---------------------------------------------------------------------- scenarios from files
def scenario_file(tmp_path: Path, reference: str, half_width: float = 3.0, name: str = "sc.toml") -> Path:
    path = tmp_path / name
    path.write_text(
        f'[reference]\n{reference}\n\n[[regions]]\nlabel = "drivable"\n'
        f"band = {{ right = {-half_width}, left = {half_width} }}\n"
    )
    return path


def write_csv(path: Path, pts: np.ndarray, header: str = "x,y") -> Path:
    np.savetxt(path, pts, delimiter=",", header=header, comments="", fmt="%.6f")
    return path


def test_a_noisy_straight_is_refused_with_a_smoothing_that_passes(tmp_path: Path) -> None:
    """The user's case (a straight recorded every 1 cm with 2 cm of noise), 200 m long: the curvature
    check refuses it and names a smoothing; that smoothing loads, and the plan along it succeeds."""
    n = 20_000
    rng = np.random.default_rng(5)
    pts = np.column_stack([0.01 * np.arange(n), np.zeros(n)]) + rng.uniform(-0.02, 0.02, (n, 2))
    write_csv(tmp_path / "trace.csv", pts)
    raw = scenario_file(tmp_path, 'file = "trace.csv"')
    with pytest.raises(ScenarioError) as info:
        load_scenario(raw)
    message = str(info.value)
    assert "reference.file" in message and "curvature reaches" in message
    value = float(message.split("reference.smoothing = ")[1].split(" ")[0])
    fixed = scenario_file(tmp_path, f'file = "trace.csv"\nsmoothing = {value}', name="fixed.toml")
    sc = load_scenario(fixed)
    assert sc.reference_info is not None and sc.reference_info.max_deviation <= value
    plan = busplan.plan(sc)
    assert plan.solved


def test_a_smoothed_reference_is_planned_and_reported(tmp_path: Path) -> None:
    truth, _, _ = centreline(0.02)
    pts = truth + np.random.default_rng(11).uniform(-0.02, 0.02, truth.shape)
    write_csv(tmp_path / "trace.csv", pts)
    path = scenario_file(tmp_path, 'file = "trace.csv"\nsmoothing = 0.05\nspacing = 0.5')
    out = tmp_path / "plan.json"
    r = runner.invoke(app, ["plan", str(path), "-o", str(out)])
    assert r.exit_code == 0, r.output
    assert "smoothed 7500 points within 0.05 m" in r.stdout and "max deviation" in r.stdout
    ref = json.loads(out.read_text())["reference"]
    assert ref["file"] == "trace.csv" and ref["kind"] == "csv" and ref["input_points"] == len(pts)
    assert ref["smoothing"] == 0.05 and 0.0 < ref["max_deviation"] <= 0.05
    check = runner.invoke(app, ["check", str(path)])
    assert check.exit_code == 0 and f"max deviation {ref['max_deviation']:.4f} m" in check.stdout


def test_gpx_round_trips_through_the_projection_to_a_millimetre(tmp_path: Path) -> None:
    """A few hundred points in the local frame → lat/lon (9 decimals, as GPX files hold them) → read
    back: the same points to 1 mm; and the geodesic distance from the origin (pyproj.Geod, an
    independent computation on the ellipsoid) equals the planar one to 0.1 mm within 1 km."""
    from pyproj import Geod

    truth, _, _ = centreline(0.5)  # 301 points
    ll = unproject(truth, ORIGIN)
    gpx = tmp_path / "drive.gpx"
    body = "".join(f'<trkpt lat="{a:.9f}" lon="{b:.9f}"><ele>12.0</ele></trkpt>\n' for a, b in ll)
    gpx.write_text(
        '<?xml version="1.0"?>\n<gpx version="1.1" creator="test" xmlns="http://www.topografix.com/GPX/1/1">'
        f"<trk><name>route 4</name><trkseg>\n{body}</trkseg></trk></gpx>\n"
    )
    trace = read_trace(gpx, origin=ORIGIN)
    assert trace.kind == "gpx" and trace.origin == ORIGIN and trace.projection == local_frame(ORIGIN)
    assert np.abs(trace.points - truth).max() <= 1e-3
    _, _, dist = Geod(ellps="WGS84").inv(
        np.full(len(ll), ORIGIN[1]), np.full(len(ll), ORIGIN[0]), ll[:, 1], ll[:, 0]
    )
    assert np.abs(dist - np.hypot(*truth.T)).max() <= 1e-4
    # without an origin, the first point is the origin
    first = read_trace(gpx)
    assert first.origin == pytest.approx(tuple(ll[0]), abs=1e-9)
    assert np.abs(first.points[0]).max() < 1e-6


def test_csv_lat_lon_and_gtfs_shapes_are_projected(tmp_path: Path) -> None:
    truth, _, _ = centreline(1.0)
    ll = unproject(truth, ORIGIN)
    csv_ll = tmp_path / "ll.csv"
    np.savetxt(csv_ll, ll, delimiter=",", header="lat,lon", comments="", fmt="%.10f")
    got = read_trace(csv_ll, origin=ORIGIN)
    assert got.kind == "csv" and np.abs(got.points - truth).max() < 1e-3
    semicolons = tmp_path / "semicolons.csv"  # a spreadsheet's export in many locales
    semicolons.write_text("X; Y\n" + "".join(f"{x:.6f}; {y:.6f}\n" for x, y in truth))
    np.testing.assert_allclose(read_trace(semicolons).points, truth, atol=1e-6)
    rows = ["shape_id,shape_pt_lat,shape_pt_lon,shape_pt_sequence"]
    order = np.random.default_rng(0).permutation(len(ll))  # GTFS rows need not be in sequence
    rows += [f"4,{ll[i, 0]:.10f},{ll[i, 1]:.10f},{i + 1}" for i in order]
    rows += [f"9,{a:.10f},{b:.10f},{i}" for i, (a, b) in enumerate(ll[:5])]
    shapes = tmp_path / "shapes.txt"
    shapes.write_text("\n".join(rows) + "\n")
    got = read_trace(shapes, shape_id="4", origin=ORIGIN)
    assert got.kind == "gtfs" and np.abs(got.points - truth).max() < 1e-3
    with pytest.raises(TraceError, match=r"2 shapes; choose one with reference\.shape_id"):
        read_trace(shapes)
    with pytest.raises(TraceError, match="no shape '7'"):
        read_trace(shapes, shape_id="7")
    # the feed itself: a zip archive with shapes.txt (here in a folder) beside the other tables
    import zipfile

    feed = tmp_path / "feed.zip"
    with zipfile.ZipFile(feed, "w") as z:
        z.writestr("gtfs/stops.txt", "stop_id,stop_lat,stop_lon\n1,59.3,18.0\n")
        z.writestr("gtfs/shapes.txt", shapes.read_text())
    got = read_trace(feed, shape_id="4", origin=ORIGIN)
    assert got.kind == "gtfs" and np.abs(got.points - truth).max() < 1e-3
    with zipfile.ZipFile(tmp_path / "empty.zip", "w") as z:
        z.writestr("stops.txt", "stop_id\n")
    with pytest.raises(TraceError, match=r"has no shapes\.txt"):
        read_trace(tmp_path / "empty.zip")


@pytest.mark.parametrize(
    ("name", "text", "needle"),
    [
        ("a.csv", "", "empty"),
        ("b.csv", "east,north\n1,2\n3,4\n", "no columns x, y"),
        ("c.csv", "x,y\n0,0\n1,abc\n", "line 3, column 'y': 'abc' is not a number"),
        ("d.csv", "lat,lon\n91,0\n89,0\n", "not on the Earth"),
        ("e.gpx", "<gpx><trk>", "XML error"),
        ("f.gpx", "<kml></kml>", "not <gpx>"),
        ("g.gpx", "<gpx><trk><trkseg></trkseg></trk></gpx>", "no track points"),
        ("h.kml", "<kml></kml>", "unsupported trace type"),
        ("i.csv", "x,y\n0,0\n", "1 point(s)"),
        ("j.mcap", "not a bag", "cannot read the bag"),
        ("k.zip", "not a zip", "not a zip archive"),
    ],
)
def test_malformed_trace_files_exit_2_naming_the_file_and_field(
    tmp_path: Path, name: str, text: str, needle: str
) -> None:
    (tmp_path / name).write_text(text)
    path = scenario_file(tmp_path, f'file = "{name}"')
    r = runner.invoke(app, ["check", str(path)])
    assert r.exit_code == 2
    assert "reference.file" in r.stderr and name in r.stderr and needle in r.stderr, r.stderr
    assert "Traceback" not in r.stderr


@pytest.mark.parametrize(
    ("reference", "field", "needle"),
    [
        ('points = [[0, 0], [10, 0]]\nfile = "t.csv"', "reference", "not both"),
        ('points = [[0, 0], [10, 0]]\ntopic = "/odom"', "reference.topic", "read from a file"),
        ("points = [[0, 0], [10, 0]]\nspacing = 0.5", "reference.spacing", "set reference.smoothing"),
        ("points = [[0, 0], [10, 0]]\nsmoothing = -0.1", "reference.smoothing", "positive"),
        ('file = "missing.csv"', "reference.file", "no such file"),
        ('file = "t.csv"\norigin = [95.0, 0.0]', "reference.origin", "|lat| ≤ 90"),
        ('file = "t.csv"\ntopic = "/odom"', "reference.file", "not a ROS 2 bag"),
    ],
)
def test_reference_keys_are_checked(tmp_path: Path, reference: str, field: str, needle: str) -> None:
    write_csv(tmp_path / "t.csv", centreline(1.0)[0])
    path = scenario_file(tmp_path, reference)
    r = runner.invoke(app, ["check", str(path)])
    assert r.exit_code == 2 and f"{path}: {field}:" in r.stderr and needle in r.stderr, r.stderr


# ---------------------------------------------------------------------- ROS 2 bags
def write_bag(folder: Path, storage: str) -> np.ndarray:
    """A rosbag2 with an Odometry topic, a PoseStamped topic, a Path topic and a String topic, all
    along the centreline (1 m steps); returns the points."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    T = store.types
    pts = centreline(1.0)[0]

    def header(k: int) -> object:
        return T["std_msgs/msg/Header"](
            stamp=T["builtin_interfaces/msg/Time"](sec=1_700_000_000 + k, nanosec=0), frame_id="odom"
        )

    def pose(p: np.ndarray) -> object:
        return T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=float(p[0]), y=float(p[1]), z=0.0),
            orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
        )

    cov = np.zeros(36)
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer(folder, version=9, storage_plugin=plugin) as w:
        odom = w.add_connection("/odom", "nav_msgs/msg/Odometry", typestore=store)
        stamped = w.add_connection("/pose", "geometry_msgs/msg/PoseStamped", typestore=store)
        path = w.add_connection("/route", "nav_msgs/msg/Path", typestore=store)
        text = w.add_connection("/chatter", "std_msgs/msg/String", typestore=store)
        for k, p in enumerate(pts):
            t = (1_700_000_000 + k) * 10**9
            msg = T["nav_msgs/msg/Odometry"](
                header=header(k),
                child_frame_id="base_link",
                pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose(p), covariance=cov),
                twist=T["geometry_msgs/msg/TwistWithCovariance"](
                    twist=T["geometry_msgs/msg/Twist"](
                        linear=T["geometry_msgs/msg/Vector3"](x=1.0, y=0.0, z=0.0),
                        angular=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
                    ),
                    covariance=cov,
                ),
            )
            w.write(odom, t, store.serialize_cdr(msg, "nav_msgs/msg/Odometry"))
            ps = T["geometry_msgs/msg/PoseStamped"](header=header(k), pose=pose(p))
            w.write(stamped, t, store.serialize_cdr(ps, "geometry_msgs/msg/PoseStamped"))
        route = T["nav_msgs/msg/Path"](
            header=header(0),
            poses=[T["geometry_msgs/msg/PoseStamped"](header=header(0), pose=pose(p)) for p in pts[::-1]],
        )
        w.write(
            path,
            10**18,
            store.serialize_cdr(T["nav_msgs/msg/Path"](header=header(0), poses=[]), "nav_msgs/msg/Path"),
        )
        w.write(path, 2 * 10**18, store.serialize_cdr(route, "nav_msgs/msg/Path"))  # the last one counts
        w.write(text, 10**18, store.serialize_cdr(T["std_msgs/msg/String"](data="hi"), "std_msgs/msg/String"))
    return pts


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_a_bag_written_with_rosbags_is_read_back_as_the_reference(tmp_path: Path, storage: str) -> None:
    pts = write_bag(tmp_path / "drive", storage)
    odom = read_trace(tmp_path / "drive", topic="/odom")
    assert odom.kind == "rosbag2" and odom.frame_id == "odom" and odom.msgtype == "nav_msgs/msg/Odometry"
    assert odom.start_ns == 1_700_000_000 * 10**9
    np.testing.assert_array_equal(odom.points, pts)
    np.testing.assert_array_equal(read_trace(tmp_path / "drive", topic="/pose").points, pts)
    np.testing.assert_array_equal(read_trace(tmp_path / "drive" / "metadata.yaml", topic="/pose").points, pts)
    np.testing.assert_array_equal(read_trace(tmp_path / "drive", topic="/route").points, pts[::-1])
    # the storage file alone (no metadata.yaml) reads the same
    single = next((tmp_path / "drive").glob("*.mcap" if storage == "mcap" else "*.db3"))
    np.testing.assert_array_equal(read_trace(single, topic="/odom").points, pts)
    with pytest.raises(
        TraceError, match=r"choose the topic with reference.topic.*/odom \(nav_msgs/msg/Odometry\)"
    ):
        read_trace(tmp_path / "drive")
    with pytest.raises(TraceError, match="topic '/chatter' is a std_msgs/msg/String"):
        read_trace(tmp_path / "drive", topic="/chatter")
    with pytest.raises(TraceError, match="no topic '/gps'; the bag has /chatter, /odom, /pose, /route"):
        read_trace(tmp_path / "drive", topic="/gps")


def test_plan_writes_a_bag_that_reads_back_as_the_plan(tmp_path: Path) -> None:
    """plan --bag: the path's poses are the plan file's, in the reference bag's frame and time; the
    body envelope's triangles cover the body at every planned pose; the envelope outlines close."""
    from rosbags.highlevel import AnyReader

    pts = write_bag(tmp_path / "drive", "mcap")
    path = scenario_file(tmp_path, 'file = "drive"\ntopic = "/odom"\nsmoothing = 0.05', half_width=3.5)
    plan_file, bag = tmp_path / "plan.json", tmp_path / "plan.mcap"
    r = runner.invoke(app, ["plan", str(path), "-o", str(plan_file), "--bag", str(bag)])
    assert r.exit_code == 0, r.output
    assert "ROS 2 bag drive, topic /odom (nav_msgs/msg/Odometry), frame odom" in r.stdout
    plan = json.loads(plan_file.read_text())
    assert plan["reference"]["topic"] == "/odom" and plan["reference"]["frame_id"] == "odom"
    got: dict[str, object] = {}
    with AnyReader([bag]) as reader:
        for conn, stamp, raw in reader.messages():
            got[conn.topic] = reader.deserialize(raw, conn.msgtype)
            assert stamp == 1_700_000_000 * 10**9
    p = plan["path"]
    msg = got["/busplan/path"]
    assert msg.header.frame_id == "odom"  # type: ignore[attr-defined]
    poses = msg.poses  # type: ignore[attr-defined]
    assert len(poses) == len(p["x"])
    xy = np.array([[q.pose.position.x, q.pose.position.y] for q in poses])
    yaw = np.array([2 * math.atan2(q.pose.orientation.z, q.pose.orientation.w) for q in poses])
    np.testing.assert_allclose(xy, np.column_stack([p["x"], p["y"]]), atol=1e-9)
    np.testing.assert_allclose(np.angle(np.exp(1j * (yaw - np.array(p["heading"])))), 0.0, atol=1e-9)
    ref = got["/busplan/reference"].poses  # type: ignore[attr-defined]
    ref_xy = np.array([[q.pose.position.x, q.pose.position.y] for q in ref])
    assert shapely.distance(shapely.points(ref_xy), shapely.LineString(pts)).max() < 0.06
    markers = got["/busplan/envelope"].markers  # type: ignore[attr-defined]
    fill = markers[0]
    assert fill.type == 11 and len(fill.points) % 3 == 0  # TRIANGLE_LIST
    corners = np.array([[q.x, q.y] for q in fill.points]).reshape(-1, 3, 2)
    covered = shapely.union_all([shapely.Polygon(c) for c in corners])
    sc = load_scenario(path)
    for k in range(0, len(p["x"]), 10):
        body = shapely.Polygon(body_outlines(sc.bus, p["x"][k], p["y"][k], p["heading"][k])[0][1])
        assert body.difference(covered).area < 1e-6
    lines = [m for m in markers if m.type == 4]  # LINE_STRIP
    assert lines and all(m.points[0].x == m.points[-1].x and m.points[0].y == m.points[-1].y for m in lines)


def test_plan_bag_path_is_checked_before_planning(tmp_path: Path) -> None:
    write_bag(tmp_path / "drive", "mcap")
    path = scenario_file(tmp_path, 'file = "drive"\ntopic = "/odom"\nsmoothing = 0.05')
    r = runner.invoke(app, ["plan", str(path), "--bag", str(tmp_path / "plan.bag")])
    assert r.exit_code == 2 and "a plan bag is one MCAP file" in r.stderr
    single = next((tmp_path / "drive").glob("*.mcap"))
    before = single.read_bytes()
    r = runner.invoke(app, ["plan", str(path), "--bag", str(single)])  # a file of the bag folder read
    assert r.exit_code == 2 and "refusing to overwrite" in r.stderr
    scenario_single = scenario_file(
        tmp_path, f'file = "drive/{single.name}"\ntopic = "/odom"\nsmoothing = 0.05', name="single.toml"
    )
    r = runner.invoke(app, ["plan", str(scenario_single), "--bag", str(single)])
    assert r.exit_code == 2 and "refusing to overwrite" in r.stderr
    assert single.read_bytes() == before


# ---------------------------------------------------------------------- import-trace
def test_import_trace_writes_a_skeleton_that_loads_and_pins_the_origin(tmp_path: Path) -> None:
    truth, _, _ = centreline(0.05)
    rng = np.random.default_rng(2)
    ll = unproject(truth + rng.uniform(-0.02, 0.02, truth.shape), ORIGIN)
    gpx = tmp_path / "traces" / "drive.gpx"
    gpx.parent.mkdir()
    gpx.write_text(
        "<gpx version='1.1'><trk><trkseg>"
        + "".join(f"<trkpt lat='{a:.9f}' lon='{b:.9f}'/>" for a, b in ll)
        + "</trkseg></trk></gpx>"
    )
    out = tmp_path / "scenarios" / "drive.toml"
    out.parent.mkdir()
    raw = runner.invoke(app, ["import-trace", str(gpx), "-o", str(out)])
    assert raw.exit_code == 2 and "--smoothing 0.05" in raw.stderr and not out.exists()
    assert str(gpx) in raw.stderr  # the trace is named, not the scenario that was not written
    r = runner.invoke(
        app, ["import-trace", str(gpx), "--smoothing", "0.05", "--half-width", "3", "-o", str(out)]
    )
    assert r.exit_code == 0, r.output
    assert "origin lat 59.329" in r.stdout and "max deviation" in r.stdout
    text = out.read_text()
    assert text.startswith("# Generated by: busplan import-trace") and 'file = "../traces/drive.gpx"' in text
    sc = load_scenario(out)
    assert sc.reference_info is not None and sc.reference_info.trace is not None
    assert sc.reference_info.trace.origin == pytest.approx(tuple(ll[0]), abs=1e-9)
    assert sc.reference_info.max_deviation <= 0.05
    assert busplan.plan(sc).solved
    # never over its input
    r = runner.invoke(app, ["import-trace", str(gpx), "--smoothing", "0.05", "-o", str(gpx)])
    assert r.exit_code == 2 and "refusing to overwrite" in r.stderr
    r = runner.invoke(app, ["import-trace", str(gpx), "--origin", "north", "-o", str(out)])
    assert r.exit_code == 2 and "--origin: expected LAT,LON" in r.stderr


def test_scenario_from_dict_reads_a_relative_trace_from_the_working_directory(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    pts, s_true, _ = centreline(1.0)
    write_csv(tmp_path / "t.csv", pts)
    monkeypatch.chdir(tmp_path)
    sc = scenario_from_dict(
        {
            "reference": {"file": "t.csv"},
            "regions": [{"label": "drivable", "band": {"right": -3.0, "left": 3.0}}],
        }
    )
    assert sc.reference_info is not None and sc.reference_info.smoothing is None
    assert sc.reference.length == pytest.approx(s_true[-1], abs=0.01)


# ---------------------------------------------------------------------- the bundled example
EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def test_bundled_recorded_turn_is_what_the_generator_writes_and_plans(tmp_path: Path) -> None:
    import importlib.util
    import sys

    spec = importlib.util.spec_from_file_location("make_examples", EXAMPLES / "make_examples.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("make_examples", module)
    spec.loader.exec_module(module)
    module.recorded_turn(tmp_path)
    for name in ("recorded_turn.gpx", "recorded_turn.toml"):
        assert (tmp_path / name).read_text() == (EXAMPLES / "traces" / name).read_text()
    sc = load_scenario(EXAMPLES / "traces" / "recorded_turn.toml")
    assert sc.reference_info is not None and sc.reference_info.max_deviation <= 0.05
    plan = busplan.plan(sc)
    assert (
        plan.solved and plan.verdict is not None and (plan.verdict.max_overhang_exit or 0.0) > 0.3
    )  # it sweeps a kerb


def test_the_scenario_figure_shows_the_given_points_within_the_smoothing_band() -> None:
    from busplan.viz.plotting import figure_scenario

    sc = load_scenario(EXAMPLES / "traces" / "recorded_turn.toml")
    fig = figure_scenario(sc)
    assert len(fig.axes) == 3
    dots = next(line for line in fig.axes[2].get_lines() if line.get_label() == "given points")
    assert np.abs(np.asarray(dots.get_ydata())).max() <= 0.05 + 1e-9
    plain = load_scenario(EXAMPLES / "right_turn.toml")
    assert len(figure_scenario(plain).axes) == 2
