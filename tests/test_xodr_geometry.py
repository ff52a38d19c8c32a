"""OpenDRIVE reference lines: every plan-view primitive against an independent truth (a circle, the
Fresnel integrals of a textbook clothoid, dense integration of the heading, the polynomials
themselves), and the records of two real CARLA maps joined end to end."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.special import fresnel

from busplan.maps.errors import MapError
from busplan.maps.xodr_geometry import (
    MAX_CURVATURE,
    STATION_TOLERANCE,
    GeometryRecordError,
    PlanView,
    Record,
    plan_view,
)

MAPS = Path(__file__).resolve().parent / "data" / "maps"


@pytest.mark.parametrize("kappa", [0.05, -0.12, 1e-17])
def test_arc_lies_on_its_circle(kappa: float) -> None:
    r = Record(5.0, 10.0, -3.0, 0.7, 40.0, "arc", (kappa,))
    ds = np.linspace(0.0, 40.0, 81)
    x, y, h = r.evaluate(ds)
    if abs(kappa) < 1e-12:  # a straight line
        assert np.allclose(np.hypot(x - 10.0, y + 3.0), ds, atol=1e-12)
        return
    cx, cy = 10.0 - math.sin(0.7) / kappa, -3.0 + math.cos(0.7) / kappa
    assert np.max(np.abs(np.hypot(x - cx, y - cy) - 1.0 / abs(kappa))) < 1e-9
    assert np.allclose(h, 0.7 + kappa * ds, atol=1e-12)


def test_clothoid_from_zero_curvature_matches_the_fresnel_integrals() -> None:
    c = 0.004  # curvature rate [1/m²]
    r = Record(0.0, 0.0, 0.0, 0.0, 60.0, "spiral", (0.0, c * 60.0))
    ds = np.linspace(0.0, 60.0, 121)
    x, y, h = r.evaluate(ds)
    a = 1.0 / math.sqrt(c)  # the clothoid's parameter: x + iy = a√π (C + iS)(l / (a√π))
    s, cc = fresnel(ds / (a * math.sqrt(math.pi)))
    assert np.max(np.hypot(x - a * math.sqrt(math.pi) * cc, y - a * math.sqrt(math.pi) * s)) < 1e-9
    assert np.allclose(h, 0.5 * c * ds * ds, atol=1e-12)


@pytest.mark.parametrize(("k0", "k1"), [(0.02, 0.1), (0.1, -0.05), (-0.08, -0.01)])
def test_spiral_matches_dense_integration_of_its_heading(k0: float, k1: float) -> None:
    length = 50.0
    r = Record(2.0, 100.0, 50.0, -1.2, length, "spiral", (k0, k1))
    c = (k1 - k0) / length

    def f(dist: float, q: np.ndarray) -> list[float]:
        th = -1.2 + k0 * dist + 0.5 * c * dist * dist
        return [math.cos(th), math.sin(th)]

    ds = np.linspace(0.0, length, 51)
    ref = solve_ivp(f, (0.0, length), [100.0, 50.0], t_eval=ds, rtol=1e-12, atol=1e-12, method="DOP853")
    x, y, _ = r.evaluate(ds)
    assert np.max(np.hypot(x - ref.y[0], y - ref.y[1])) < 1e-7


def test_poly3_follows_its_polynomial_at_its_arc_length() -> None:
    p = (0.5, 0.1, 0.004, -0.0001)
    r = Record(0.0, 0.0, 0.0, 0.0, 30.0, "poly3", p)
    ds = np.linspace(0.0, 30.0, 3001)
    u, v, h = r.local(ds)
    assert np.allclose(v, p[0] + p[1] * u + p[2] * u**2 + p[3] * u**3, atol=1e-12)
    # consecutive points are their stations apart along the curve (chords of a fine polyline)
    chord = np.hypot(np.diff(u), np.diff(v))
    assert abs(float(np.sum(chord)) - 30.0) < 1e-5
    assert np.allclose(np.tan(h), p[1] + 2 * p[2] * u + 3 * p[3] * u**2, atol=1e-12)


@pytest.mark.parametrize("normalized", [True, False])
def test_param_poly3_maps_stations_linearly_to_its_parameter(normalized: bool) -> None:
    q = (0.0, 20.0, 1.0, -0.5, 0.0, 0.0, 3.0, -1.0)
    r = Record(0.0, 1.0, 2.0, 0.3, 20.0, "paramPoly3", (*q, 1.0 if normalized else 0.0))
    ds = np.linspace(0.0, 20.0, 11)
    u, v, _ = r.local(ds)
    t = ds / 20.0 if normalized else ds
    assert np.allclose(u, q[0] + q[1] * t + q[2] * t**2 + q[3] * t**3, atol=1e-12)
    assert np.allclose(v, q[4] + q[5] * t + q[6] * t**2 + q[7] * t**3, atol=1e-12)


def test_plan_view_continues_on_its_end_tangents() -> None:
    pv = PlanView(
        (Record(0.0, 0.0, 0.0, 0.0, 10.0, "line"), Record(10.0, 10.0, 0.0, 0.0, 10.0, "arc", (0.1,)))
    )
    x, y, _h = pv.evaluate([-2.0, 25.0])
    assert (x[0], y[0]) == pytest.approx((-2.0, 0.0))
    xe, ye, he = pv.evaluate([20.0])
    assert x[1] == pytest.approx(xe[0] + 5.0 * math.cos(he[0])) and y[1] == pytest.approx(
        ye[0] + 5.0 * math.sin(he[0])
    )


@pytest.mark.parametrize("name", ["carla_Town01.xodr", "carla_Town10HD.xodr"])
def test_real_maps_records_join_end_to_end(name: str) -> None:
    """Each record's end (evaluated) is the next record's given start: within 1 cm in position and
    1 mrad in heading on every road of both maps (the maps' own rounding), which holds only if
    lines and arcs are evaluated right."""
    root = ET.parse(MAPS / name).getroot()
    worst, worst_h, joints = 0.0, 0.0, 0
    for road in root.findall("road"):
        pv = plan_view(road.find("planView"))
        for a, b in zip(pv.records, pv.records[1:], strict=False):
            x, y, h = a.evaluate([a.length])
            worst = max(worst, math.hypot(float(x[0]) - b.x, float(y[0]) - b.y))
            worst_h = max(worst_h, abs(math.remainder(float(h[0]) - b.hdg, 2 * math.pi)))
            joints += 1
    assert joints > 100
    assert worst < 0.01 and worst_h < 1e-3


def test_town01_road_0_at_10_m() -> None:
    root = ET.parse(MAPS / "carla_Town01.xodr").getroot()
    road = next(r for r in root.findall("road") if r.get("id") == "0")
    x, y, h = plan_view(road.find("planView")).evaluate([10.0])
    assert (float(x[0]), float(y[0]), float(h[0])) == pytest.approx(
        (374.589998, -0.014688, 3.141061), abs=1e-5
    )


def test_bad_records_name_the_record() -> None:
    el = ET.fromstring(
        '<planView><geometry s="0" x="0" y="0" hdg="0" length="5"><clothoid/></geometry></planView>'
    )
    with pytest.raises(GeometryRecordError, match=r"geometry\[0\]: unknown geometry 'clothoid'"):
        plan_view(el)
    el = ET.fromstring(
        '<planView><geometry s="0" x="0" y="nan" hdg="0" length="5"><line/></geometry></planView>'
    )
    with pytest.raises(GeometryRecordError, match="'y' must be finite"):
        plan_view(el)


def records(*geometries: str) -> ET.Element:
    """A ``<planView>`` of the given ``<geometry>`` elements."""
    return ET.fromstring(f"<planView>{''.join(geometries)}</planView>")


def geometry(s: float = 0.0, length: str = "10", shape: str = "<line/>") -> str:
    return f'<geometry s="{s}" x="0" y="0" hdg="0" length="{length}">{shape}</geometry>'


@pytest.mark.parametrize(
    ("view", "words"),
    [
        (records(geometry(length="-60")), r"geometry\[0\]: attribute 'length' must be > 0, got '-60'"),
        (records(geometry(length="0")), r"geometry\[0\]: attribute 'length' must be > 0, got '0'"),
        (records(geometry(length="1e8")), r"geometry\[0\]: attribute 'length' must be ≤ 1e\+07, got '1e8'"),
        (records(geometry(length="inf")), r"geometry\[0\]: attribute 'length' must be finite, got 'inf'"),
        (records(geometry(s=-5.0)),
         r"geometry\[0\]: attribute 's' is -5; the first record must start at s = 0"),
        (records(geometry(), geometry(s=5.0)),
         r"geometry\[1\]: attribute 's' is 5, but geometry\[0\] ends at s = 10 \(its s \+ length\): "
         r"the records overlap by 5 m; they must run end to end within 0\.05 m"),
        (records(geometry(), geometry(s=12.0)), r"geometry\[1\]: .* the records leave a gap of 2 m"),
        (records(geometry(shape='<arc curvature="-1e5"/>')),
         r"geometry\[0\]/arc: attribute 'curvature' is '-1e5' 1/m, a radius of 1e-05 m"),
        (records(geometry(shape='<spiral curvStart="-200" curvEnd="0"/>')),
         r"geometry\[0\]/spiral: attribute 'curvStart' is '-200' 1/m"),
        (records(geometry(shape='<poly3 a="0" b="x" c="0" d="0"/>')),
         r"geometry\[0\]/poly3: attribute 'b' must be a number, got 'x'"),
        (records(geometry(shape='<paramPoly3 aU="0" bU="1" cU="0" dU="0" aV="0" bV="0" cV="0" dV="0" '
                                'pRange="weird"/>')),
         r"geometry\[0\]/paramPoly3: attribute 'pRange' must be one of normalized, arcLength, got 'weird'"),
        (records(), r"planView: no geometry records"),
    ],
)  # fmt: skip
def test_records_that_cannot_describe_a_road_are_refused_naming_the_record(
    view: ET.Element, words: str
) -> None:
    with pytest.raises(GeometryRecordError, match=words):
        plan_view(view)


def test_records_within_the_tolerances_are_read() -> None:
    """A record starting half the station tolerance after the previous one's end, and an arc and a
    spiral at the curvature bound, are a valid reference line; the error is a MapError."""
    view = plan_view(
        records(
            geometry(length="10"),
            geometry(s=10.0 + STATION_TOLERANCE / 2, shape=f'<arc curvature="{MAX_CURVATURE}"/>'),
            geometry(
                s=20.0 + STATION_TOLERANCE / 2, shape=f'<spiral curvStart="-{MAX_CURVATURE}" curvEnd="0"/>'
            ),
        )
    )
    assert len(view.records) == 3 and view.length == pytest.approx(30.0 + STATION_TOLERANCE / 2)
    assert issubclass(GeometryRecordError, MapError)
