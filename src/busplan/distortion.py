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

from busplan.geometry import ReferencePath
from busplan.model import body_to_cartesian, pose_from_road

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class PointOffsets:
    """Linearised road-aligned offsets of P body points at N stations, each array (N, P).

    s_hat: ŝ [m]; e_hat: exact ê_y at the reference [m]; a = ∂ê_y/∂e_y [-]; b = ∂ê_y/∂e_ψ [m/rad].
    """

    s_hat: FloatArray
    e_hat: FloatArray
    a: FloatArray
    b: FloatArray


class BodyModel(Protocol):
    """How a planner linearises the road-aligned offsets of body points."""

    name: str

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
    x, y, th = pose_from_road(path, s, e_y, e_psi)
    p = body_to_cartesian(x, y, th, px, py)
    hint = s[:, None] + px[None, :] * np.cos(e_psi)[:, None] - py[None, :] * np.sin(e_psi)[:, None]
    return path.to_road(p, hint)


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


BODY_MODELS: dict[str, type[ArcCircle] | type[FiniteDifference]] = {
    "arc-circle": ArcCircle,
    "finite-difference": FiniteDifference,
}
