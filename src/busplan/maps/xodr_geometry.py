"""The reference line of an OpenDRIVE road: its plan-view records evaluated in closed form.

An OpenDRIVE ``<planView>`` is a sequence of ``<geometry>`` records, each starting at station s₀
with a position (x₀, y₀) and heading h₀ and running ``length`` metres. Each is evaluated in its
own local frame (u along h₀, v to the left) at the distance l = s − s₀ along it:

- ``line``: (l, 0), heading 0;
- ``arc`` of curvature κ: (sin κl / κ, (1 − cos κl) / κ), heading κl;
- ``spiral`` (clothoid) from curvature k₀ to k₁: heading θ(l) = k₀ l + c l²/2 with
  c = (k₁ − k₀)/length. Completing the square, θ = (c/2)(l + k₀/c)² − k₀²/(2c), and the
  substitution t = (l + k₀/c)·√(|c|/π) turns ∫cos θ and ∫sin θ into the Fresnel integrals
  C(t) and S(t) (scipy.special.fresnel). An arc when c = 0;
- ``poly3``: v(u) = a + b u + c u² + d u³ with l the arc length along the curve: u(l) inverts
  ∫₀ᵘ √(1 + v'(τ)²) dτ = l (16-point Gauss–Legendre quadrature, Newton's method), heading
  atan v'(u);
- ``paramPoly3``: (u(p), v(p)) cubic in p, with p = l / length (``pRange="normalized"``, the
  default) or p = l (``"arcLength"``): the linear map from station to parameter that OpenDRIVE
  tools use, heading atan2(v'(p), u'(p)).

The global point is (x₀, y₀) + R(h₀)(u, v), its heading h₀ plus the local one. Stations beyond the
last record continue on its end tangent.

:func:`plan_view` refuses records that cannot describe a road (:class:`GeometryRecordError`): every
number must be finite, a length in (0, :data:`MAX_LENGTH`], an arc's or a spiral's curvature at most
:data:`MAX_CURVATURE` in magnitude, and the records must run end to end from s = 0: each starts where the one
before ends (s + length) within :data:`STATION_TOLERANCE`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.special import fresnel

from busplan.maps.xodr_attributes import RecordError, number, text

FloatArray = NDArray[np.float64]
Kind = Literal["line", "arc", "spiral", "poly3", "paramPoly3"]

#: Gauss–Legendre nodes and weights on [0, 1] for the arc length of poly3 records.
_GL_X, _GL_W = np.polynomial.legendre.leggauss(16)
_GL_X, _GL_W = 0.5 * (_GL_X + 1.0), 0.5 * _GL_W


#: A plan-view record that cannot be read: an unknown kind, a missing or bad parameter, or records
#: that do not run end to end. The same class as every OpenDRIVE record error (a :class:`MapError`).
GeometryRecordError = RecordError

#: How far [m] a record may start from where the previous one ends (its s + length), and the first
#: from s = 0: 5 cm. Map writers carry stations at full precision (both CARLA test maps agree to
#: 3e-14 m); 5 cm leaves room for files written with rounded stations and still refuses records
#: that overlap or leave gaps, which would place the road's stations on the wrong record.
STATION_TOLERANCE = 0.05

#: The largest curvature [1/m] an arc or a spiral may have: 100 1/m, a radius of 1 cm. No road,
#: kerb or sidewalk corner bends that tightly (the tightest record of both CARLA test maps is
#: 0.245 1/m, radius 4.1 m), so a larger value is an error in the map (a −1e12 typed for −1e−2),
#: while the tight corners of real maps' sidewalk and parking roads, which the map reader also
#: reads, still load.
MAX_CURVATURE = 100.0

#: The longest record or road [m]: 10,000 km, a quarter of the Earth's circumference. Longer is an
#: error in the map.
MAX_LENGTH = 1e7


@dataclass(frozen=True)
class Record:
    """One ``<geometry>`` record: start station s [m], start point (x, y) [m], start heading hdg
    [rad], length [m], its kind and parameters (arc: curvature; spiral: curvStart, curvEnd; poly3:
    a, b, c, d; paramPoly3: aU, bU, cU, dU, aV, bV, cV, dV and 1 for a normalized range, 0 for arc
    length)."""

    s: float
    x: float
    y: float
    hdg: float
    length: float
    kind: Kind
    params: tuple[float, ...] = ()

    def local(self, ds: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(u, v, heading) in the record's local frame at distances ``ds`` [m] along it."""
        dist = np.asarray(ds, dtype=float)
        k, p = self.kind, self.params
        if k == "line":
            return dist.copy(), np.zeros_like(dist), np.zeros_like(dist)
        if k == "arc":
            return _arc(dist, p[0])
        if k == "spiral":
            return _spiral(dist, p[0], (p[1] - p[0]) / self.length if self.length > 0 else 0.0)
        if k == "poly3":
            return _poly3(dist, p)
        if k == "paramPoly3":
            return _param_poly3(dist / self.length if p[8] else dist, p)
        raise GeometryRecordError(f"unknown plan-view geometry {k!r}")

    def evaluate(self, ds: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Global (x, y [m], heading [rad]) at distances ``ds`` [m] along the record."""
        u, v, h = self.local(ds)
        c, s = math.cos(self.hdg), math.sin(self.hdg)
        return self.x + c * u - s * v, self.y + s * u + c * v, self.hdg + h


def _arc(dist: FloatArray, k: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Local (u, v, heading) of an arc of curvature k (a line when k = 0)."""
    if abs(k) < 1e-15:
        return dist.copy(), np.zeros_like(dist), np.zeros_like(dist)
    return np.sin(k * dist) / k, (1.0 - np.cos(k * dist)) / k, k * dist


def _spiral(dist: FloatArray, k0: float, c: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Local (u, v, heading) of a clothoid starting at curvature k0 with curvature rate c [1/m²]."""
    if abs(c) < 1e-15:
        return _arc(dist, k0)
    scale = math.sqrt(math.pi / abs(c))
    sign = 1.0 if c > 0 else -1.0
    l0 = k0 / c
    phi = -k0 * k0 / (2.0 * c)
    s1, c1 = fresnel((dist + l0) / scale)
    s0, c0 = fresnel(l0 / scale)
    dc, ds = scale * (c1 - c0), sign * scale * (s1 - s0)  # ∫cos(sign π t²/2), ∫sin(...) dl
    u = math.cos(phi) * dc - math.sin(phi) * ds
    v = math.sin(phi) * dc + math.cos(phi) * ds
    return u, v, k0 * dist + 0.5 * c * dist * dist


def _poly3(dist: FloatArray, p: tuple[float, ...]) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Local (u, v, heading) of v(u) = a + b u + c u² + d u³ at arc lengths dist."""
    a, b, c, d = p[:4]

    def slope(u: FloatArray) -> FloatArray:
        return b + 2.0 * c * u + 3.0 * d * u * u

    def arclength(u: FloatArray) -> FloatArray:
        t = u[..., None] * _GL_X
        return np.asarray(u * np.sum(_GL_W * np.sqrt(1.0 + slope(t) ** 2), axis=-1))

    u = dist / math.sqrt(1.0 + b * b)
    for _ in range(30):
        step = (arclength(u) - dist) / np.sqrt(1.0 + slope(u) ** 2)
        u = u - step
        if np.max(np.abs(step), initial=0.0) < 1e-12:
            break
    v = a + b * u + c * u * u + d * u**3
    return u, v, np.arctan(slope(u))


def _param_poly3(p: FloatArray, q: tuple[float, ...]) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Local (u, v, heading) of the cubic (u(p), v(p)) at parameters p."""
    au, bu, cu, du, av, bv, cv, dv = q[:8]
    u = au + bu * p + cu * p * p + du * p**3
    v = av + bv * p + cv * p * p + dv * p**3
    return u, v, np.arctan2(bv + 2.0 * cv * p + 3.0 * dv * p * p, bu + 2.0 * cu * p + 3.0 * du * p * p)


@dataclass(frozen=True)
class PlanView:
    """A road's reference line: its records in station order."""

    records: tuple[Record, ...]

    @property
    def length(self) -> float:
        """The reference line's length [m]."""
        last = self.records[-1]
        return last.s + last.length

    def evaluate(self, s: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(x, y [m], heading [rad]) at stations ``s`` [m]; beyond the ends, on the end tangents."""
        st = np.atleast_1d(np.asarray(s, dtype=float))
        starts = np.array([r.s for r in self.records])
        which = np.clip(np.searchsorted(starts, st, side="right") - 1, 0, len(self.records) - 1)
        x, y, h = np.empty(len(st)), np.empty(len(st)), np.empty(len(st))
        for k in np.unique(which):
            r = self.records[int(k)]
            sel = which == k
            ds = st[sel] - r.s
            inside = np.clip(ds, 0.0, r.length)
            xi, yi, hi = r.evaluate(inside)
            extra = ds - inside  # beyond the record's ends: straight on along its tangent there
            x[sel], y[sel], h[sel] = xi + extra * np.cos(hi), yi + extra * np.sin(hi), hi
        return x, y, h


_PARAMS: dict[str, tuple[str, ...]] = {
    "line": (),
    "arc": ("curvature",),
    "spiral": ("curvStart", "curvEnd"),
    "poly3": ("a", "b", "c", "d"),
    "paramPoly3": ("aU", "bU", "cU", "dU", "aV", "bV", "cV", "dV"),
}

#: The parameters that are curvatures [1/m] (bounded by MAX_CURVATURE), and paramPoly3's ranges.
_CURVATURES = frozenset({"curvature", "curvStart", "curvEnd"})
_P_RANGES = ("normalized", "arcLength")


def plan_view(element: Any) -> PlanView:
    """The :class:`PlanView` of a ``<planView>`` XML element (xml.etree).

    Guarantees at least one record. Every number is finite, every length in (0, MAX_LENGTH], each
    arc's or spiral's curvature within ±MAX_CURVATURE, a paramPoly3's pRange normalized or arcLength,
    and the records run end to end from s = 0 within STATION_TOLERANCE. Anything else raises
    :class:`GeometryRecordError` naming the record (``planView/geometry[i]``), the attribute and the
    value found."""
    records = [_record(g, f"planView/geometry[{i}]") for i, g in enumerate(element.findall("geometry"))]
    if not records:
        raise GeometryRecordError("planView: no geometry records")
    _check_end_to_end(records)
    return PlanView(tuple(records))


def _record(g: Any, where: str) -> Record:
    """One ``<geometry>`` element as a :class:`Record`, its numbers checked as :func:`plan_view` says."""
    kids = list(g)
    if not kids or kids[0].tag not in _PARAMS:
        tag = kids[0].tag if kids else "(none)"
        raise GeometryRecordError(f"{where}: unknown geometry {tag!r}; known: {', '.join(_PARAMS)}")
    kind: Kind = kids[0].tag
    s0, x0, y0, h0 = (number(g, key, where) for key in ("s", "x", "y", "hdg"))
    length = number(g, "length", where, positive=True, maximum=MAX_LENGTH)
    params = tuple(_parameter(kids[0], key, f"{where}/{kind}") for key in _PARAMS[kind])
    if kind == "paramPoly3":
        p_range = text(kids[0], "pRange", f"{where}/{kind}", default="normalized", choices=_P_RANGES)
        params += (0.0 if p_range == "arcLength" else 1.0,)
    return Record(s0, x0, y0, h0, length, kind, params)


def _parameter(element: Any, key: str, where: str) -> float:
    """A geometry's parameter: a finite number. A curvature must lie within ±MAX_CURVATURE."""
    value = number(element, key, where)
    if key in _CURVATURES and abs(value) > MAX_CURVATURE:
        raise GeometryRecordError(
            f"{where}: attribute {key!r} is {element.get(key)!r} 1/m, a radius of {1.0 / abs(value):.3g} m; "
            f"a road bends at most {MAX_CURVATURE:g} 1/m (radius {1.0 / MAX_CURVATURE:g} m)"
        )
    return value


def _check_end_to_end(records: list[Record]) -> None:
    """Refuse records that do not run end to end from s = 0 within :data:`STATION_TOLERANCE`: a
    :class:`GeometryRecordError` naming the record, its s and where it should start."""
    end = 0.0
    for i, r in enumerate(records):
        step = r.s - end
        if abs(step) > STATION_TOLERANCE:
            where = f"planView/geometry[{i}]: attribute 's' is {r.s:g}"
            if i == 0:
                raise GeometryRecordError(f"{where}; the first record must start at s = 0")
            what = f"overlap by {-step:g} m" if step < 0 else f"leave a gap of {step:g} m"
            raise GeometryRecordError(
                f"{where}, but geometry[{i - 1}] ends at s = {end:g} (its s + length): the records {what}; "
                f"they must run end to end within {STATION_TOLERANCE:g} m"
            )
        end = r.s + r.length
