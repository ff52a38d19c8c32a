"""The articulated bus's body points in the road-aligned frame (docs/articulated.md §3).

The planner's state at station i is the middle axle's (e_y, e_ψ) and the articulation φ. A front
section point q (planning frame, origin at the middle axle M) sits at p = M + R(θ) q; a rear section
point q (joint frame, origin at the joint J = M − d t(θ), x along the rear section) at
p = J + R(θ − φ) q. The constant term is the exact projection (ŝ, ê_y) = T(p̂) of p at the
linearisation (the rear points' projection starts from the joint's own foot point). Moving M by
n(s̄) de_y, turning the whole bus about M by de_ψ and the rear section about J by −dφ moves p by
dp = n(s̄) de_y + J(p − M) de_ψ for a front point and dp = n(s̄) de_y + (−d n_θ + J R(θ − φ) q) de_ψ
− J R(θ − φ) q dφ for a rear one (n_θ the normal of the front section). With φ_loc the point's own
section's heading relative to the road at ŝ, the partials are either

- the gradient of the projection (body model "projection", the default; as
  :class:`busplan.planning.distortion.ExactProjection`): ∇_p ê = n(ŝ), so with
  w = x_q cos φ_loc − y_q sin φ_loc

      front:  a = cos(ē_ψ − φ_loc),          b = w,                              c = 0;
      rear:   a = cos(ē_ψ − φ̄ − φ_loc),      b = w − d cos(φ̄ + φ_loc),           c = −w;

- or those of the offset at fixed ŝ of the line through p̂ along the point's own section (direction
  t_k, left normal n_k; body model "exact", as :class:`busplan.planning.distortion.ExactLine`):
  (n(ŝ)·n_k) dê = n_k·dp, n(ŝ)·n_k = cos φ_loc, clipped at 0.05 for a point facing across the road,

      front:  a = cos ē_ψ / cos φ_loc,            b = x_q / cos φ_loc,                  c = 0;
      rear:   a = cos(ē_ψ − φ̄) / cos φ_loc,      b = (x_q − d cos φ̄) / cos φ_loc,      c = −x_q / cos φ_loc,

with c = ∂ê_y/∂φ [m/rad] (x_q < 0 behind the joint, so c > 0: the rear section swings left as φ
grows).
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from busplan.core.geometry import ReferencePath
from busplan.core.vehicle import ArticulatedBus, PointSet
from busplan.planning.distortion import PointOffsets

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


@dataclass(frozen=True)
class SectionPoints:
    """The planner's points of an articulated bus: body, low part (wheels) and overhang corners,
    each with a mask of the points on the rear section (whose coordinates are in the joint frame)."""

    body: PointSet
    body_rear: BoolArray
    wheels: PointSet
    wheels_rear: BoolArray
    corners: PointSet
    corners_rear: BoolArray

    @classmethod
    def of(
        cls, bus: ArticulatedBus, edge_points: int, face_points: int, wheelbase_points: int
    ) -> SectionPoints:
        """The points of ``bus`` at the densities of the rigid bus's settings (see
        :meth:`ArticulatedBus.section_points`), read-only arrays, made once per bus and densities
        (every plan of one bus asks for the same)."""
        return _section_points(bus, edge_points, face_points, wheelbase_points)

    @classmethod
    def _make(
        cls, bus: ArticulatedBus, edge_points: int, face_points: int, wheelbase_points: int
    ) -> SectionPoints:
        """:meth:`of`, made anew."""
        (bf, br), (wf, wr), (cf, cr) = (
            bus.section_points(edge_points, face_points),
            bus.low_points(wheelbase_points),
            bus.overhang_corners(),
        )

        def rear(front: PointSet, back: PointSet) -> BoolArray:
            return np.r_[np.zeros(len(front), bool), np.ones(len(back), bool)]

        return cls(
            PointSet.concat(bf, br), rear(bf, br), PointSet.concat(wf, wr), rear(wf, wr),
            PointSet.concat(cf, cr), rear(cf, cr),
        )  # fmt: skip


@lru_cache(maxsize=16)
def _section_points(
    bus: ArticulatedBus, edge_points: int, face_points: int, wheelbase_points: int
) -> SectionPoints:
    """:meth:`SectionPoints.of`, kept: the point sets with their arrays made read-only."""
    pts = SectionPoints._make(bus, edge_points, face_points, wheelbase_points)
    for points, rear in (
        (pts.body, pts.body_rear),
        (pts.wheels, pts.wheels_rear),
        (pts.corners, pts.corners_rear),
    ):
        rear.setflags(write=False)
        for f in fields(PointSet):
            getattr(points, f.name).setflags(write=False)
    return pts


def articulated_offsets(
    path: ReferencePath,
    bus: ArticulatedBus,
    s: FloatArray,
    z: FloatArray,
    px: FloatArray,
    py: FloatArray,
    rear: BoolArray,
    projection: bool = True,
) -> PointOffsets:
    """Offsets (ŝ, ê_y, a, b, c) (N, P) of points (px, py) (P,) — rear-section points (``rear``) in
    the joint frame, the others in the planning frame — with the middle axle at stations s (N,) and
    states z (N, 3) = (e_y, e_ψ, φ): the gradient of the projection, or with ``projection`` False
    the fixed-station line's partials (module docstring)."""
    ey, ep, ph = z[:, 0], z[:, 1], z[:, 2]
    n, p = len(s), len(px)
    s_hat, e_hat = np.empty((n, p)), np.empty((n, p))
    a, b, c = np.empty((n, p)), np.empty((n, p)), np.zeros((n, p))
    d = bus.joint_offset
    front = ~rear
    if front.any():
        qx, qy = px[front][None, :], py[front][None, :]
        sh, eh, cos_loc, sin_loc = path.body_feet(s, ey, ep, px[front], py[front])
        s_hat[:, front], e_hat[:, front] = sh, eh
        if projection:
            a[:, front] = np.cos(ep)[:, None] * cos_loc + np.sin(ep)[:, None] * sin_loc
            b[:, front] = qx * cos_loc - qy * sin_loc
        else:
            k = np.maximum(cos_loc, 0.05)
            a[:, front] = np.cos(ep)[:, None] / k
            b[:, front] = qx / k
    if rear.any():
        qx, qy = px[rear][None, :], py[rear][None, :]
        sh, eh, cos_loc, sin_loc = path.section_feet(s, ey, ep, ph, d, px[rear], py[rear])
        s_hat[:, rear], e_hat[:, rear] = sh, eh
        if projection:
            w = qx * cos_loc - qy * sin_loc
            rel, art = (ep - ph)[:, None], ph[:, None]
            a[:, rear] = np.cos(rel) * cos_loc + np.sin(rel) * sin_loc
            b[:, rear] = w - d * (np.cos(art) * cos_loc - np.sin(art) * sin_loc)
            c[:, rear] = -w
        else:
            k = np.maximum(cos_loc, 0.05)
            a[:, rear] = np.cos(ep - ph)[:, None] / k
            b[:, rear] = (qx - d * np.cos(ph)[:, None]) / k
            c[:, rear] = -qx / k
    return PointOffsets(s_hat, e_hat, a, b, c)
