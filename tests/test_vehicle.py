"""Bus: presets against their published sources, validation, and the body point sets.

Truths: the paper's bus (docs/design.md §1: wheelbase 6 m, overhangs 3.34 m front / 2.66 m rear, width
2.54 m; u_max 0.18 1/m, u' 0.05 1/m²), the Mercedes-Benz Citaro technical information (length 11,950 mm,
width 2,550 mm, wheelbase 5,845 mm, overhangs 2,705/3,400 mm) and the AASHTO CITY-BUS design vehicle
(25 ft wheelbase, 7 ft / 8 ft overhangs, 8.5 ft width, 40 ft long; metric table 7.6 / 2.1 / 2.4 / 2.6 m).
Point sets are checked against the rectangle x ∈ [−rear_overhang, wheelbase + front_overhang],
y ∈ [−width/2, width/2] computed here, not against the methods' own output.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from busplan.core.errors import BusplanError, VehicleError
from busplan.core.vehicle import PRESETS, Bus, Part, PointSet

FT = 0.3048  # [m]


# ---------------------------------------------------------------------------------------- presets
def test_citybus_preset_is_the_papers_bus_and_the_default() -> None:
    bus = Bus.preset("citybus-12m")
    assert (bus.wheelbase, bus.front_overhang, bus.rear_overhang, bus.width) == (6.0, 3.34, 2.66, 2.54)
    assert (bus.max_curvature, bus.max_curvature_rate) == (0.18, 0.05)
    assert bus.length == pytest.approx(12.0, abs=1e-12)
    assert bus == Bus()
    assert bus.name == "citybus-12m"


def test_citaro_preset_matches_the_data_sheet() -> None:
    bus = Bus.preset("citaro-12m")
    assert (bus.wheelbase, bus.front_overhang, bus.rear_overhang, bus.width) == (5.845, 2.705, 3.40, 2.55)
    assert bus.length == pytest.approx(11.950, abs=1e-9)  # the data sheet's overall length
    assert (bus.max_curvature, bus.max_curvature_rate) == (0.18, 0.05)


def test_aashto_city_bus_preset_matches_the_design_vehicle() -> None:
    bus = Bus.preset("aashto-city-bus")
    assert (bus.wheelbase, bus.front_overhang, bus.rear_overhang, bus.width) == (7.6, 2.1, 2.4, 2.6)
    # the metric values round the U.S. customary ones to 0.1 m
    for value, feet in (
        (bus.wheelbase, 25),
        (bus.front_overhang, 7),
        (bus.rear_overhang, 8),
        (bus.width, 8.5),
    ):
        assert value == pytest.approx(feet * FT, abs=0.05)
    assert bus.length == pytest.approx(40 * FT, abs=0.15)


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_every_preset_has_length_equal_to_the_sum_of_its_parts(name: str) -> None:
    bus = Bus.preset(name)
    assert bus.length == pytest.approx(bus.rear_overhang + bus.wheelbase + bus.front_overhang, abs=1e-12)
    assert bus.front - bus.rear == pytest.approx(bus.length, abs=1e-12)
    assert bus.half_width == bus.width / 2
    assert bus.name == name


def test_preset_overrides_replace_only_the_given_fields() -> None:
    bus = Bus.preset("citaro-12m", width=2.6, max_curvature=0.15)
    assert bus.width == 2.6
    assert bus.max_curvature == 0.15
    assert (bus.wheelbase, bus.front_overhang, bus.rear_overhang) == (5.845, 2.705, 3.40)
    assert bus.name == "citaro-12m"
    assert Bus.preset("citaro-12m").width == 2.55  # the preset itself is unchanged


def test_unknown_preset_names_it_and_lists_the_known_ones() -> None:
    with pytest.raises(VehicleError, match=r"'minibus'.*aashto-city-bus, citaro-12m, citybus-12m"):
        Bus.preset("minibus")


def test_unknown_override_field_is_named() -> None:
    with pytest.raises(VehicleError, match="wheel_base"):
        Bus.preset("citybus-12m", wheel_base=6.0)


def test_bad_override_value_is_named() -> None:
    with pytest.raises(VehicleError, match="width"):
        Bus.preset("citybus-12m", width=-2.0)


# ---------------------------------------------------------------------------------------- validation
POSITIVE = ["wheelbase", "width", "max_curvature", "max_curvature_rate"]
OVERHANGS = ["front_overhang", "rear_overhang"]
NOT_NUMBERS = [np.nan, np.inf, -np.inf, "6", None, True]


@pytest.mark.parametrize("field", POSITIVE)
@pytest.mark.parametrize("value", [0.0, 0, -1.0, *NOT_NUMBERS])
def test_invalid_positive_dimension_raises_vehicle_error_naming_the_field(field: str, value: object) -> None:
    with pytest.raises(VehicleError, match=field) as info:
        Bus(**{field: value})  # type: ignore[arg-type]
    assert isinstance(info.value, BusplanError)
    assert isinstance(info.value, ValueError)


@pytest.mark.parametrize("field", OVERHANGS)
@pytest.mark.parametrize("value", [-0.1, -3.0, *NOT_NUMBERS])
def test_invalid_overhang_raises_vehicle_error_naming_the_field(field: str, value: object) -> None:
    with pytest.raises(VehicleError, match=field):
        Bus(**{field: value})  # type: ignore[arg-type]


@pytest.mark.parametrize("field", OVERHANGS)
def test_zero_overhang_is_allowed(field: str) -> None:
    bus = Bus(**{field: 0.0})  # type: ignore[arg-type]
    assert getattr(bus, field) == 0.0


def test_numpy_numbers_are_accepted() -> None:
    bus = Bus(wheelbase=np.float64(6.5), width=np.float32(2.5), front_overhang=np.int64(3))  # type: ignore[arg-type]
    assert bus.length == pytest.approx(6.5 + 3 + 2.66)


def test_bus_is_immutable_and_reports_its_dimensions() -> None:
    bus = Bus()
    with pytest.raises(dataclasses.FrozenInstanceError):
        bus.width = 3.0  # type: ignore[misc]
    assert bus.as_dict() == {
        "wheelbase": 6.0,
        "front_overhang": 3.34,
        "rear_overhang": 2.66,
        "width": 2.54,
        "max_curvature": 0.18,
        "max_curvature_rate": 0.05,
    }


# ---------------------------------------------------------------------------------------- point sets
BUSES = [Bus.preset(name) for name in sorted(PRESETS)] + [Bus(front_overhang=0.0, rear_overhang=0.0)]


def expected_part(bus: Bus, x: np.ndarray) -> np.ndarray:
    """Rear overhang behind the rear axle, front overhang ahead of the front axle, else wheelbase."""
    return np.select([x < 0.0, x > bus.wheelbase], [Part.REAR_OVERHANG, Part.FRONT_OVERHANG], Part.WHEELBASE)


def check_consistent(pts: PointSet) -> None:
    n = len(pts)
    for name in ("x", "y", "part", "side", "spacing"):
        assert getattr(pts, name).shape == (n,)


@pytest.mark.parametrize("bus", BUSES, ids=lambda b: f"{b.name}-{b.front_overhang}")
@pytest.mark.parametrize("k", [2, 3, 7, 25])
def test_edge_points_are_equispaced_bumper_to_bumper_on_both_sides(bus: Bus, k: int) -> None:
    """2K points: K per side edge, equispaced from the rear bumper to the front bumper (corners
    included); left side y = +w/2 with side +1, right y = −w/2 with side −1; parts by the axles."""
    pts = bus.edge_points(k)
    check_consistent(pts)
    assert len(pts) == 2 * k
    rear, front, w = -bus.rear_overhang, bus.wheelbase + bus.front_overhang, bus.width / 2
    for side in (1, -1):
        on = pts.side == side
        assert on.sum() == k
        np.testing.assert_allclose(pts.y[on], side * w)
        x = np.sort(pts.x[on])
        np.testing.assert_allclose(x, np.linspace(rear, front, k), atol=1e-12)
        np.testing.assert_allclose(np.diff(x), bus.length / (k - 1), atol=1e-12)
        np.testing.assert_allclose(pts.spacing[on], bus.length / (k - 1), atol=1e-12)
    corners = {(round(x, 9), round(y, 9)) for x, y in zip(pts.x, pts.y, strict=True)}
    for c in ((rear, w), (rear, -w), (front, w), (front, -w)):
        assert (round(c[0], 9), round(c[1], 9)) in corners
    np.testing.assert_array_equal(pts.part, expected_part(bus, pts.x))


def test_edge_points_parts_split_at_the_axles() -> None:
    """citybus, K = 13: x every 1 m from −2.66 to 9.34; x < 0 rear, 0 ≤ x ≤ 6 wheelbase, > 6 front."""
    bus = Bus()
    pts = bus.edge_points(13)
    left = pts.side == 1
    x = pts.x[left]
    np.testing.assert_allclose(x, np.arange(13) - 2.66, atol=1e-12)
    expected = [0, 0, 0, 1, 1, 1, 1, 1, 1, 2, 2, 2, 2]
    np.testing.assert_array_equal(pts.part[left], expected)
    assert sorted(set(pts.part.tolist())) == [Part.REAR_OVERHANG, Part.WHEELBASE, Part.FRONT_OVERHANG]


@pytest.mark.parametrize("k", [1, 0, -3])
def test_too_few_edge_points_raise_vehicle_error(k: int) -> None:
    with pytest.raises(VehicleError, match="at least 2"):
        Bus().edge_points(k)
    with pytest.raises(VehicleError, match="at least 2"):
        Bus().wheelbase_points(k)


@pytest.mark.parametrize("bus", BUSES, ids=lambda b: f"{b.name}-{b.front_overhang}")
@pytest.mark.parametrize("m", [2, 5, 11])
def test_wheelbase_points_cover_the_wheelbase_on_both_sides(bus: Bus, m: int) -> None:
    pts = bus.wheelbase_points(m)
    check_consistent(pts)
    assert len(pts) == 2 * m
    for side in (1, -1):
        on = pts.side == side
        np.testing.assert_allclose(np.sort(pts.x[on]), np.linspace(0.0, bus.wheelbase, m), atol=1e-12)
        np.testing.assert_allclose(pts.y[on], side * bus.width / 2)
        np.testing.assert_allclose(pts.spacing[on], bus.wheelbase / (m - 1))
    assert pts.x.min() == 0.0
    assert pts.x.max() == pytest.approx(bus.wheelbase, abs=1e-12)
    assert np.all(pts.part == Part.WHEELBASE)


@pytest.mark.parametrize("bus", BUSES, ids=lambda b: f"{b.name}-{b.front_overhang}")
def test_corners_are_the_body_rectangle_corners(bus: Bus) -> None:
    pts = bus.corners()
    check_consistent(pts)
    front, rear, w = bus.wheelbase + bus.front_overhang, -bus.rear_overhang, bus.width / 2
    expected = np.array([[front, w], [front, -w], [rear, w], [rear, -w]])  # FL, FR, RL, RR
    np.testing.assert_allclose(np.stack([pts.x, pts.y], axis=1), expected, atol=1e-12)
    np.testing.assert_array_equal(pts.side, [1, -1, 1, -1])
    np.testing.assert_array_equal(pts.part, expected_part(bus, pts.x))
    # the outline holds the same four corners, counter-clockwise (positive signed area = L·w)
    out = bus.outline()
    assert {tuple(np.round(c, 9)) for c in out} == {tuple(np.round(c, 9)) for c in expected}
    area = 0.5 * np.sum(out[:, 0] * np.roll(out[:, 1], -1) - np.roll(out[:, 0], -1) * out[:, 1])
    assert area == pytest.approx(bus.length * bus.width)
    wb = bus.wheelbase_outline()
    assert wb[:, 0].min() == 0.0
    assert wb[:, 0].max() == bus.wheelbase
    area = 0.5 * np.sum(wb[:, 0] * np.roll(wb[:, 1], -1) - np.roll(wb[:, 0], -1) * wb[:, 1])
    assert area == pytest.approx(bus.wheelbase * bus.width)


@pytest.mark.parametrize("bus", BUSES, ids=lambda b: f"{b.name}-{b.front_overhang}")
@pytest.mark.parametrize("n", [1, 2, 5])
def test_face_points_lie_strictly_between_the_corners_of_each_bumper(bus: Bus, n: int) -> None:
    """n points on each bumper, equispaced with the corners as their (excluded) neighbours, side 0."""
    pts = bus.face_points(n)
    check_consistent(pts)
    assert len(pts) == 2 * n
    w = bus.width / 2
    front, rear = bus.wheelbase + bus.front_overhang, -bus.rear_overhang
    for x_face in (front, rear):
        on = np.isclose(pts.x, x_face, atol=1e-12)
        assert on.sum() == n
        y = np.sort(pts.y[on])
        assert np.all((y > -w) & (y < w))
        np.testing.assert_allclose(y, -w + bus.width * np.arange(1, n + 1) / (n + 1), atol=1e-12)
    np.testing.assert_array_equal(pts.side, 0)
    np.testing.assert_allclose(pts.spacing, bus.width / (n + 1))
    np.testing.assert_array_equal(pts.part, expected_part(bus, pts.x))


def test_face_points_zero_and_negative() -> None:
    assert len(Bus().face_points(0)) == 0
    with pytest.raises(VehicleError, match="≥ 0"):
        Bus().face_points(-1)


def test_point_sets_concatenate() -> None:
    bus = Bus()
    both = PointSet.concat(bus.edge_points(5), bus.corners(), bus.face_points(2))
    check_consistent(both)
    assert len(both) == 10 + 4 + 4
    np.testing.assert_array_equal(both.x[10:14], bus.corners().x)
