"""Interpolating cubic splines: the C² piecewise cubic through given knots and values.

A cubic per interval [t_i, t_{i+1}], written in the local variable d = t − t_i,

    y(t) = c_0 + c_1 d + c_2 d² + c_3 d³,

is fixed by the values y_i, y_{i+1} and the slopes m_i, m_{i+1} at its ends (Hermite form). The
slopes follow from continuity of y'' at every interior knot: with Δ_i = t_{i+1} − t_i and the chord
slopes δ_i = (y_{i+1} − y_i)/Δ_i,

    Δ_i m_{i−1} + 2(Δ_{i−1} + Δ_i) m_i + Δ_{i−1} m_{i+1} = 3(Δ_i δ_{i−1} + Δ_{i−1} δ_i),

one tridiagonal system closed by two end conditions: **clamped** (m_0, m_{n−1} given), **natural**
(y'' = 0 at both ends) or **not-a-knot** (y''' continuous at t_1 and t_{n−2}). These are the same
conditions, and the same spline, as ``scipy.interpolate.CubicSpline``; busplan has its own so that
reading a scenario does not import scipy.interpolate (a tenth of a second at start-up).

The system is solved by the Thomas algorithm: every condition above gives a matrix whose
elimination keeps positive pivots (diagonally dominant rows, and for not-a-knot a first pivot that
the second row restores to Δ_0 + Δ_1).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


def _thomas(sub: FloatArray, diag: FloatArray, sup: FloatArray, rhs: FloatArray) -> FloatArray:
    """x with sub[i]·x[i−1] + diag[i]·x[i] + sup[i]·x[i+1] = rhs[i] for every column of rhs (n×d);
    sub[0] and sup[n−1] are ignored. The sweeps run over Python floats: a loop of n steps on numbers
    costs less than importing a compiled or LAPACK banded solver at start-up."""
    n = len(diag)
    a, b, c = sub.tolist(), diag.tolist(), sup.tolist()
    cols = [rhs[:, k].tolist() for k in range(rhs.shape[1])]
    cp = [0.0] * n
    den = b[0]
    cp[0] = c[0] / den
    for x in cols:
        x[0] /= den
    for i in range(1, n):
        den = b[i] - a[i] * cp[i - 1]
        cp[i] = c[i] / den if i < n - 1 else 0.0
        for x in cols:
            x[i] = (x[i] - a[i] * x[i - 1]) / den
    for i in range(n - 2, -1, -1):
        for x in cols:
            x[i] -= cp[i] * x[i + 1]
    return np.array(cols).T


@dataclass(frozen=True)
class CubicSpline:
    """A piecewise cubic in t with values in R^d.

    knots: t_0 < … < t_{n−1}, shape (n,).
    coef: (n − 1, 4, d), the coefficients c_0..c_3 of each interval in the local variable t − t_i
    (lowest order first). Outside [t_0, t_{n−1}] the first and last cubics are continued.
    """

    knots: FloatArray
    coef: FloatArray

    @classmethod
    def interpolate(
        cls,
        t: ArrayLike,
        y: ArrayLike,
        bc: str = "not-a-knot",
        end_slopes: tuple[ArrayLike, ArrayLike] | None = None,
    ) -> CubicSpline:
        """The C² cubic spline through (t_i, y_i).

        t: strictly increasing knots, shape (n,), n ≥ 2 (n ≥ 4 for not-a-knot).
        y: values, shape (n, d).
        bc: "not-a-knot", "natural" or "clamped"; "clamped" takes ``end_slopes`` = (y'(t_0), y'(t_{n−1})).
        """
        t = np.asarray(t, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        n = len(t)
        if y.ndim != 2 or y.shape[0] != n:
            raise ValueError(f"values must have shape (n, d) with n = {n}, got {y.shape}")
        need = 4 if bc == "not-a-knot" else 2
        if n < need:
            raise ValueError(f"a {bc} cubic spline needs at least {need} knots, got {n}")
        dt = np.diff(t)
        if not (dt > 0).all():
            raise ValueError("spline knots must be strictly increasing")
        slope = np.diff(y, axis=0) / dt[:, None]
        sub = np.zeros(n)
        diag = np.zeros(n)
        sup = np.zeros(n)
        rhs = np.zeros_like(y)
        # interior rows: Δ_i m_{i−1} + 2(Δ_{i−1} + Δ_i) m_i + Δ_{i−1} m_{i+1} = 3(Δ_i δ_{i−1} + Δ_{i−1} δ_i)
        sub[1:-1] = dt[1:]
        diag[1:-1] = 2.0 * (dt[:-1] + dt[1:])
        sup[1:-1] = dt[:-1]
        rhs[1:-1] = 3.0 * (dt[1:, None] * slope[:-1] + dt[:-1, None] * slope[1:])
        if bc == "clamped":
            if end_slopes is None:
                raise ValueError("a clamped cubic spline needs end_slopes")
            diag[0] = diag[-1] = 1.0
            rhs[0] = np.asarray(end_slopes[0], dtype=np.float64)
            rhs[-1] = np.asarray(end_slopes[1], dtype=np.float64)
        elif bc == "natural":
            # y''(t_0) = 0: 2 m_0 + m_1 = 3 δ_0; y''(t_{n−1}) = 0: m_{n−2} + 2 m_{n−1} = 3 δ_{n−2}
            diag[0], sup[0], rhs[0] = 2.0, 1.0, 3.0 * slope[0]
            sub[-1], diag[-1], rhs[-1] = 1.0, 2.0, 3.0 * slope[-1]
        elif bc == "not-a-knot":
            # y''' continuous at t_1 and at t_{n−2}, with m_2 (m_{n−3}) eliminated by the next row
            d0, d1 = dt[0], dt[1]
            diag[0], sup[0] = d1, d0 + d1
            rhs[0] = ((d0 + 2.0 * (d0 + d1)) * d1 * slope[0] + d0**2 * slope[1]) / (d0 + d1)
            e0, e1 = dt[-1], dt[-2]
            sub[-1], diag[-1] = e0 + e1, e1
            rhs[-1] = (e0**2 * slope[-2] + (2.0 * (e0 + e1) + e0) * e1 * slope[-1]) / (e0 + e1)
        else:
            raise ValueError(f"unknown end condition {bc!r}: use not-a-knot, natural or clamped")
        m = _thomas(sub, diag, sup, np.ascontiguousarray(rhs))
        coef = np.empty((n - 1, 4, y.shape[1]))
        coef[:, 0] = y[:-1]
        coef[:, 1] = m[:-1]
        coef[:, 2] = (3.0 * slope - 2.0 * m[:-1] - m[1:]) / dt[:, None]
        coef[:, 3] = (m[:-1] + m[1:] - 2.0 * slope) / dt[:, None] ** 2
        return cls(t, coef)

    def __call__(self, t: ArrayLike, nu: int = 0) -> FloatArray:
        """The spline's ``nu``-th derivative (0..3) at ``t``, shape t.shape + (d,)."""
        t = np.asarray(t, dtype=np.float64)
        flat = t.ravel()
        i = np.clip(np.searchsorted(self.knots, flat, side="right") - 1, 0, len(self.knots) - 2)
        d = (flat - self.knots[i])[:, None]
        c = self.coef[i]
        if nu == 0:
            out = c[:, 0] + d * (c[:, 1] + d * (c[:, 2] + d * c[:, 3]))
        elif nu == 1:
            out = c[:, 1] + d * (2.0 * c[:, 2] + d * 3.0 * c[:, 3])
        elif nu == 2:
            out = 2.0 * c[:, 2] + 6.0 * d * c[:, 3]
        elif nu == 3:
            out = np.broadcast_to(6.0 * c[:, 3], (len(flat), c.shape[2])).copy()
        else:
            raise ValueError(f"derivative order must be 0..3, got {nu}")
        return out.reshape(*t.shape, c.shape[2])
