"""Body points in the road-aligned frame: exact offsets and their linearisation (paper §III-B/C).

For every station i and body point q = (x_q, y_q) (vehicle frame), at the linearisation reference
(s̄_i, ē_y, ē_ψ) of the rear axle:

1. p̂ = Cartesian position of q; (ŝ, ê_y) = T(p̂), the exact normal projection (the constant term).
2. With ŝ held fixed, ê_y(e_y, e_ψ) ≈ ê_y + a·(e_y − ē_y) + b·(e_ψ − ē_ψ), where ê_y(e_y, e_ψ) is the
   offset at station ŝ of the line through q parallel to the bus axis.

A body model provides a and b. :class:`ArcCircle` (the paper, eqs. 2–5) models that line in the
road-aligned frame as a circle of radius |ρ + y_q| (ρ = 1/κ_r(s̄)) centred at
c = (s̄ + ρ sin ē_ψ, ē_y − ρ cos ē_ψ), so ê_y = c_ey + sgn(ρ)·sqrt(r² − (ŝ − c_s)²), a = 1 and, with
Δ = ŝ − s̄ and Q = sqrt(cos² ē_ψ + 2κ(y_q + Δ sin ē_ψ) + κ²(y_q² − Δ²)),

    b = [sin ē_ψ (2(y_q + Δ sin ē_ψ) + κ(y_q² − Δ²)) / (Q + cos ē_ψ) + Δ cos ē_ψ] / Q,

an algebraically equivalent form of ∂ê_y/∂e_ψ = ρ sin ē_ψ + |ρ| cos ē_ψ (ŝ − c_s)/sqrt(r² − (ŝ − c_s)²)
that has no 1/κ and tends to the exact straight-road value (Δ + y_q sin ē_ψ)/cos² ē_ψ as κ → 0; it
holds for both turn directions. :class:`FiniteDifference` computes the same two partials from
central differences of the exact T (accurate, six more projections per point).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from busplan.core.geometry import ReferencePath
from busplan.core.vehicle import Bus, Part, PointSet

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class PointOffsets:
    """Linearised road-aligned offsets of P body points at N stations, each array (N, P).

    s_hat: ŝ [m]; e_hat: exact ê_y at the reference [m]; a = ∂ê_y/∂e_y [-]; b = ∂ê_y/∂e_ψ [m/rad];
    c = ∂ê_y/∂φ [m/rad] for an articulated bus (None for a rigid one).
    """

    s_hat: FloatArray
    e_hat: FloatArray
    a: FloatArray
    b: FloatArray
    c: FloatArray | None = None


class BodyModel(Protocol):
    """How a planner linearises the road-aligned offsets of body points."""

    @property
    def name(self) -> str:
        """The strategy's name (one of :data:`BODY_MODELS`)."""
        ...

    def offsets(
        self,
        path: ReferencePath,
        s: FloatArray,
        e_y: FloatArray,
        e_psi: FloatArray,
        px: FloatArray,
        py: FloatArray,
    ) -> PointOffsets:
        """Offsets of points (px, py) (P,) with the rear axle at road states (s, e_y, e_ψ) (N,)."""
        ...


def exact_offsets(
    path: ReferencePath,
    s: FloatArray,
    e_y: FloatArray,
    e_psi: FloatArray,
    px: FloatArray,
    py: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """The constant term: (ŝ, ê_y) = T(p̂) for every station and point, (N, P) each [m].

    The Newton projection starts at the hint ŝ ≈ s̄ + x_q cos ē_ψ − y_q sin ē_ψ, so the projection
    is the one belonging to the bus's own stretch of road where the path comes back near itself.
    """
    s_hat, e_hat, _, _ = path.body_feet(s, e_y, e_psi, px, py)
    return s_hat, e_hat


def arc_circle_slope(kappa: FloatArray, delta: FloatArray, y_q: FloatArray, e_psi: FloatArray) -> FloatArray:
    """b = ∂ê_y/∂e_ψ of the arc-circle approximation [m/rad] (module docstring), broadcast.

    kappa: κ_r(s̄) [1/m]; delta: ŝ − s̄ [m]; y_q: the point's lateral offset in the vehicle frame [m];
    e_psi: ē_ψ [rad]. Where the circle does not reach station ŝ (Q² ≤ 0) the straight-road value is used.
    """
    sp, cp = np.sin(e_psi), np.cos(e_psi)
    lin = y_q + delta * sp
    q2 = cp * cp + 2.0 * kappa * lin + kappa * kappa * (y_q * y_q - delta * delta)
    ok = q2 > 1e-6
    q = np.sqrt(np.where(ok, q2, 1.0))
    arc = (sp * (2.0 * lin + kappa * (y_q * y_q - delta * delta)) / (q + cp) + delta * cp) / q
    straight = (delta + y_q * sp) / (cp * cp)
    return np.where(ok, arc, straight)


@dataclass(frozen=True)
class ArcCircle:
    """The paper's arc-circle approximation of the partials, with the exact constant term."""

    name: str = "arc-circle"

    def offsets(
        self,
        path: ReferencePath,
        s: FloatArray,
        e_y: FloatArray,
        e_psi: FloatArray,
        px: FloatArray,
        py: FloatArray,
    ) -> PointOffsets:
        """The exact ŝ and ê_y (:func:`exact_offsets`), a = 1 and b of :func:`arc_circle_slope` with
        κ = κ_r(s̄)."""
        s_hat, e_hat = exact_offsets(path, s, e_y, e_psi, px, py)
        kappa = path.curvature(s)[:, None]
        b = arc_circle_slope(kappa, s_hat - s[:, None], py[None, :], e_psi[:, None])
        return PointOffsets(s_hat, e_hat, np.ones_like(e_hat), b)


@dataclass(frozen=True)
class FiniteDifference:
    """Partials of the fixed-ŝ offset from central differences of the exact T.

    ∂ê_y/∂z at fixed ŝ = ∂T_ey/∂z − m·∂T_s/∂z, where m = (∂T_ey/∂x_q)/(∂T_s/∂x_q) is the slope in the
    road-aligned frame of the line through the point parallel to the bus axis. Steps: ``h_y`` [m] for
    e_y and x_q, ``h_psi`` [rad] for e_ψ.
    """

    name: str = "finite-difference"
    h_y: float = 1e-4
    h_psi: float = 1e-5

    def offsets(
        self,
        path: ReferencePath,
        s: FloatArray,
        e_y: FloatArray,
        e_psi: FloatArray,
        px: FloatArray,
        py: FloatArray,
    ) -> PointOffsets:
        """The exact ŝ and ê_y (:func:`exact_offsets`), and a, b from central differences of T with
        steps ``h_y`` and ``h_psi``, taken at fixed ŝ (six more projections per point)."""
        s_hat, e_hat = exact_offsets(path, s, e_y, e_psi, px, py)

        def diff(dy: float, dpsi: float, dx: float, h: float) -> tuple[FloatArray, FloatArray]:
            sp, ep = exact_offsets(path, s, e_y + dy, e_psi + dpsi, px + dx, py)
            sm, em = exact_offsets(path, s, e_y - dy, e_psi - dpsi, px - dx, py)
            return (sp - sm) / (2 * h), (ep - em) / (2 * h)

        ds_y, de_y = diff(self.h_y, 0.0, 0.0, self.h_y)
        ds_p, de_p = diff(0.0, self.h_psi, 0.0, self.h_psi)
        ds_x, de_x = diff(0.0, 0.0, self.h_y, self.h_y)
        m = de_x / np.where(np.abs(ds_x) > 1e-9, ds_x, 1e-9)
        return PointOffsets(s_hat, e_hat, de_y - m * ds_y, de_p - m * ds_p)


@dataclass(frozen=True)
class ExactLine:
    """The exact partials of the fixed-ŝ offset, in closed form (no approximation of the road).

    The line through the point p̂ with the bus's direction d = (cos θ, sin θ), θ = θ_r(s̄) + ē_ψ,
    meets the normal of the reference at ŝ in r(ŝ) + e·n(ŝ) = p + λd (λ = 0 at the reference,
    because ŝ is p̂'s own foot point). Differentiating with ŝ fixed and taking the component along
    d⊥ = Jd (J the rotation by +90°): (n(ŝ)·d⊥) de = d⊥·dp, with n(ŝ)·d⊥ = cos φ,
    φ = θ − θ_r(ŝ) the bus's heading relative to the road at the point's own station. The rear axle
    moves by dp = n(s̄) de_y (d⊥·n(s̄) = cos ē_ψ), and a rotation about it moves the point by
    dp = J R(θ) q de_ψ (d⊥·J R(θ) q = x_q), so

        a = ∂ê_y/∂e_y = cos ē_ψ / cos φ,    b = ∂ê_y/∂e_ψ = x_q / cos φ.

    On a straight road φ = ē_ψ, and these are the arc-circle's straight-road limits; on a curve the
    arc-circle models the same line as a circle of curvature κ_r(s̄), which is off at the front
    corners where the curvature changes between s̄ and ŝ. The finite-difference model computes
    the same two numbers numerically (tests/test_body_models.py checks one against the other). A
    point facing across the road (cos φ ≤ 0.05) has its partials clipped at 1/0.05.
    """

    name: str = "exact"

    def offsets(
        self,
        path: ReferencePath,
        s: FloatArray,
        e_y: FloatArray,
        e_psi: FloatArray,
        px: FloatArray,
        py: FloatArray,
    ) -> PointOffsets:
        """The exact ŝ and ê_y, a = cos ē_ψ / cos φ and b = x_q / cos φ, cos φ clipped below at 0.05."""
        s_hat, e_hat, cos_phi, _ = path.body_feet(s, e_y, e_psi, px, py)  # φ: relative to the road at ŝ
        c = np.maximum(cos_phi, 0.05)
        return PointOffsets(s_hat, e_hat, np.cos(e_psi)[:, None] / c, px[None, :] / c)


@dataclass(frozen=True)
class ExactProjection:
    """The gradient of the exact projection ê_y = T_e(p(z)) itself, ŝ free (the default).

    The signed offset of p from the reference at its own foot ŝ has the gradient ∇_p ê = n(ŝ) (the
    foot's own motion is along the road and changes nothing to first order). The rear axle moves p
    by n(s̄) de_y, and a rotation about it by J R(θ) q de_ψ, so with φ = θ − θ_r(ŝ) the bus's
    heading relative to the road at ŝ

        a = ∂ê_y/∂e_y = n(ŝ)·n(s̄) = cos(ē_ψ − φ),    b = ∂ê_y/∂e_ψ = n(ŝ)·J R(θ) q = x_q cos φ − y_q sin φ.

    :class:`ExactLine` differentiates the offset of the line through p̂ at the fixed station ŝ; the
    two differ by the slope of that line in the road-aligned frame times ∂ŝ/∂z, a first-order
    difference wherever the bus is turned against the road (φ ≠ 0). With these partials a fixed
    point of the SQP satisfies the optimality conditions of the exact point constraints
    ê_y(z) ∈ [l, u], and the SQP converges faster than linearly near it; with the fixed-station
    ones it converges linearly to a nearby point that does not (docs/design.md §2). Bounded (no
    division by cos φ), also for a point facing across the road.
    """

    name: str = "projection"

    def offsets(
        self,
        path: ReferencePath,
        s: FloatArray,
        e_y: FloatArray,
        e_psi: FloatArray,
        px: FloatArray,
        py: FloatArray,
    ) -> PointOffsets:
        """The exact ŝ and ê_y, a = cos(ē_ψ − φ) and b = x_q cos φ − y_q sin φ."""
        s_hat, e_hat, cos_phi, sin_phi = path.body_feet(s, e_y, e_psi, px, py)
        c, sn = np.cos(e_psi)[:, None], np.sin(e_psi)[:, None]
        return PointOffsets(
            s_hat, e_hat, c * cos_phi + sn * sin_phi, px[None, :] * cos_phi - py[None, :] * sin_phi
        )


# ====================================================================== baselines (issue 6)
# Other ways planners represent a vehicle body, behind the same interface. Each returns the points
# it constrains (vehicle frame), an extra margin per point [m] (a circle's radius), and whether the
# planner should add the wheelbase and corner rows (only models that know the body's parts).


def _rigid(s: FloatArray, e_y: FloatArray, e_psi: FloatArray, px: FloatArray, py: FloatArray) -> PointOffsets:
    """The body as an undistorted rectangle in the (s, e_y) plane: ŝ = s + x cos e_ψ − y sin e_ψ,
    ê_y = e_y + x sin e_ψ + y cos e_ψ, linearised exactly (a = 1, b = x cos e_ψ − y sin e_ψ)."""
    c, sn = np.cos(e_psi)[:, None], np.sin(e_psi)[:, None]
    x, y = px[None, :], py[None, :]
    s_hat = s[:, None] + x * c - y * sn
    e_hat = e_y[:, None] + x * sn + y * c
    return PointOffsets(s_hat, e_hat, np.ones_like(e_hat), x * c - y * sn)


@dataclass(frozen=True)
class RigidFrenet:
    """A passenger-car planner's body: the rectangle placed rigidly in the road-aligned frame, which
    ignores the distortion of T (exact on straight roads, wrong on curves). The same rigid offsets
    serve the point-and-radius models (``circles``: Autoware path_optimizer's
    ``fitting_uniform_circle``, :func:`circle_centres`, each centre inside the corridor shrunk by the
    radius; ``half-width``: Apollo piecewise-jerk style, the rear axle inside the corridor shrunk by
    half the width), which differ only in their points and margins (:func:`body_spec`)."""

    name: str = "rigid-frenet"

    def offsets(
        self,
        path: ReferencePath,
        s: FloatArray,
        e_y: FloatArray,
        e_psi: FloatArray,
        px: FloatArray,
        py: FloatArray,
    ) -> PointOffsets:
        """The rigid rectangle's offsets: ŝ = s + x_q cos e_ψ − y_q sin e_ψ,
        ê_y = e_y + x_q sin e_ψ + y_q cos e_ψ, a = 1, b = x_q cos e_ψ − y_q sin e_ψ."""
        return _rigid(s, e_y, e_psi, px, py)


@dataclass(frozen=True)
class Lima2017:
    """After Lima et al. 2017: the body split into rear overhang, wheelbase and front overhang, each
    part's side edges treated as straight lines in the road-aligned frame — the line through the
    part's two corners, (ŝ_0, ê_0) and (ŝ_1, ê_1) = T(corners) — and evaluated at the planning-grid
    stations s_k just outside the part's extreme corner stations (ŝ_0 rounded down, ŝ_1 rounded up to
    the grid of spacing ``step``): ê(s_k) = ê_j + m (s_k − ŝ_j), m the line's slope. Linearised like
    a rigid line of the bus, ê_y = e_y + tan(e_ψ)(s_k − s) ± w cos(e_ψ): a = 1,
    b = (s_k − s)/cos² e_ψ ∓ w sin e_ψ (w the half-width, the sign the side). Between and beyond its
    corners the straight line misses the edge's bow in the road-aligned frame, which the evaluation
    at the outer grid stations over-compensates at the ends (conservative) but not in the middle.
    Its points are the 12 part corners of :func:`lima_points`; ``ends`` holds −1 (rear end) / +1
    (front end) for each, in groups of four per part: (rear, left), (rear, right), (front, left),
    (front, right)."""

    ends: tuple[int, ...]
    step: float = 0.5
    name: str = "lima2017"

    def offsets(
        self,
        path: ReferencePath,
        s: FloatArray,
        e_y: FloatArray,
        e_psi: FloatArray,
        px: FloatArray,
        py: FloatArray,
    ) -> PointOffsets:
        """Each part's side lines at the outer grid stations s_k: ŝ = s_k, ê_y = ê(s_k), a = 1,
        b = (s_k − s)/cos² e_ψ ∓ w sin e_ψ. Raises ValueError unless there is one point per ``ends``."""
        if len(px) != len(self.ends):
            raise ValueError(f"Lima2017 constrains its own {len(self.ends)} points, got {len(px)}")
        s_hat, e_hat = exact_offsets(path, s, e_y, e_psi, px, py)
        n = len(s)
        sh = s_hat.reshape(n, -1, 2, 2)  # (station, part, end, side)
        eh = e_hat.reshape(n, -1, 2, 2)
        ds = sh[:, :, 1, :] - sh[:, :, 0, :]
        slope = (eh[:, :, 1, :] - eh[:, :, 0, :]) / np.where(np.abs(ds) > 1e-9, ds, 1e-9)
        s_k = np.empty_like(sh)
        s_k[:, :, 0, :] = np.floor(sh[:, :, 0, :] / self.step + 1e-9) * self.step
        s_k[:, :, 1, :] = np.ceil(sh[:, :, 1, :] / self.step - 1e-9) * self.step
        s_flat = s_k.reshape(n, -1)
        e_flat = (eh + slope[:, :, None, :] * (s_k - sh)).reshape(n, -1)
        c = np.cos(e_psi)[:, None]
        side = np.sign(py)[None, :]
        b = (s_flat - s[:, None]) / c**2 - side * np.abs(py)[None, :] * np.sin(e_psi)[:, None]
        return PointOffsets(s_flat, e_flat, np.ones_like(e_flat), b)


def lima_points(bus: Bus) -> tuple[PointSet, tuple[int, ...]]:
    """The corners of the three parts (rear overhang, wheelbase, front overhang), both sides."""
    xs, ys, parts, ends = [], [], [], []
    for part, x0, x1 in (
        (Part.REAR_OVERHANG, bus.rear, 0.0),
        (Part.WHEELBASE, 0.0, bus.wheelbase),
        (Part.FRONT_OVERHANG, bus.wheelbase, bus.front),
    ):
        for x, end in ((x0, -1), (x1, 1)):
            for y in (bus.half_width, -bus.half_width):
                xs.append(x)
                ys.append(y)
                parts.append(part)
                ends.append(end)
    n = len(xs)
    pts = PointSet(
        np.array(xs),
        np.array(ys),
        np.array(parts, np.int8),
        np.sign(np.array(ys)).astype(np.int8),
        np.zeros(n),
    )
    return pts, tuple(ends)


def circle_centres(bus: Bus, n: int = 3) -> tuple[FloatArray, float]:
    """Autoware's fitting-uniform-circle centres x_i = i·length/(n−1) − rear_overhang [m] and the
    radius width/2 [m]."""
    unit = bus.length / (n - 1)
    return np.asarray(unit * np.arange(n) - bus.rear_overhang, dtype=np.float64), bus.half_width


@dataclass(frozen=True)
class BodySpec:
    """What a body model constrains: the model, its points (vehicle frame), an extra margin per point
    [m], and whether the planner adds the wheelbase and corner rows (models that know the parts)."""

    model: BodyModel
    points: PointSet
    margin: FloatArray
    uses_parts: bool


#: The body-approximation strategies by name.
BODY_MODELS = (
    "projection",
    "arc-circle",
    "exact",
    "finite-difference",
    "lima2017",
    "rigid-frenet",
    "circles",
    "half-width",
)


def body_spec(name: str, bus: Bus, *, edge_points: int, face_points: int, step: float) -> BodySpec:
    """The :class:`BodySpec` of strategy ``name`` (one of :data:`BODY_MODELS`) for ``bus``."""
    edges = PointSet.concat(bus.edge_points(edge_points), bus.face_points(face_points))
    zero = np.zeros(len(edges))
    if name == "arc-circle":
        return BodySpec(ArcCircle(), edges, zero, True)
    if name == "projection":
        return BodySpec(ExactProjection(), edges, zero, True)
    if name == "exact":
        return BodySpec(ExactLine(), edges, zero, True)
    if name == "finite-difference":
        return BodySpec(FiniteDifference(), edges, zero, True)
    if name == "rigid-frenet":
        return BodySpec(RigidFrenet(), edges, zero, False)
    if name == "lima2017":
        pts, ends = lima_points(bus)
        return BodySpec(Lima2017(ends, step), pts, np.zeros(len(pts)), False)
    if name == "circles":
        xc, r = circle_centres(bus)
        n = len(xc)
        pts = PointSet(xc, np.zeros(n), bus.part_of(xc), np.zeros(n, np.int8), np.zeros(n))
        return BodySpec(RigidFrenet(name="circles"), pts, np.full(n, r), False)
    if name == "half-width":
        pts = PointSet(np.zeros(1), np.zeros(1), bus.part_of(np.zeros(1)), np.zeros(1, np.int8), np.zeros(1))
        return BodySpec(RigidFrenet(name="half-width"), pts, np.full(1, bus.half_width), False)
    raise ValueError(f"unknown body model {name!r}; known: {', '.join(BODY_MODELS)}")
