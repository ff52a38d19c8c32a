"""Anchors: the stations at which the body points read their corridor bounds, and how they follow
the points' projections ŝ from one SQP iteration to the next (docs/design.md §4).

The corridor bounds are piecewise constant in s. Read at ŝ itself, they would jump whenever ŝ crosses
a cell end between two iterations, and the QP solutions would chatter by millimetres around a fixed
point they never reach. So each point reads its bounds over a *span* [lo − δ, hi + δ] of stations
(δ = ANCHOR_SLACK cells), valid wherever ŝ is in it, and the span moves only when ŝ leaves it.

A span is one anchor wide (lo = hi) until its point swings back: where the corridor itself jumps (the
corner of a curb, the end of a parked car), one QP can push ŝ across the jump onto the tight side and
the next, linearised there, push it back onto the loose side, so that the SQP alternates between two
solutions. A point whose projection leaves its span against the direction of its last move gets the
span of both places (up to SPAN_CELLS cells): its bounds are then the tightest of the two, valid at
either, and the swing ends.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

#: A point reads its corridor bounds over its span widened by this many corridor cells on each side,
#: and its span follows ŝ only when ŝ leaves that (hysteresis against chattering between cell bounds).
ANCHOR_SLACK = 0.5
#: The widest span [cells] a swinging point is given; a swing wider than this moves the span instead.
SPAN_CELLS = 4.0


@dataclass
class Anchors:
    """Where each of P points at N stations reads its corridor bounds.

    at: the projection ŝ each point's span last moved to (N, P) [m]; lo, hi: its span, lo ≤ at ≤ hi
    (N, P) [m], one anchor wide unless the point swung back; sign: the direction of its last move
    (N, P) (−1, 0 before any move, +1)."""

    at: FloatArray
    lo: FloatArray
    hi: FloatArray
    sign: NDArray[np.int8]

    def __post_init__(self) -> None:
        # C-contiguous, so that :meth:`follow` updates them through flat views
        self.at, self.lo, self.hi = (
            np.ascontiguousarray(a, dtype=np.float64) for a in (self.at, self.lo, self.hi)
        )
        self.sign = np.ascontiguousarray(self.sign, dtype=np.int8)

    @classmethod
    def first(
        cls, s_hat: FloatArray, stations: FloatArray, warm: tuple[FloatArray, FloatArray] | None, step: float
    ) -> Anchors:
        """The anchors of the first iteration: the points' projections ``s_hat`` (N, P) [m] at
        ``stations`` (N,) [m], spans one anchor wide; or, at the same stations (same points), an
        earlier plan's (its stations (M,) [m], its :meth:`stacked` anchors (M, P, 3) or their last
        ŝ alone (M, P) [m]), which the caller's :meth:`follow` moves where ŝ is more than δ away."""
        at = s_hat.copy()
        lo, hi = at.copy(), at.copy()
        old = None if warm is None else _stacked(warm[1], s_hat.shape[1])
        if warm is not None and old is not None and len(warm[0]) == len(old) > 0:
            old_s = np.asarray(warm[0], float)
            j = np.rint((stations - old_s[0]) / step).astype(np.intp)
            ok = (j >= 0) & (j < len(old_s))
            ok[ok] &= np.abs(old_s[j[ok]] - stations[ok]) < 0.01 * step
            at[ok], lo[ok], hi[ok] = old[j[ok], :, 0], old[j[ok], :, 1], old[j[ok], :, 2]
        return cls(at, lo, hi, np.zeros(at.shape, dtype=np.int8))

    def stacked(self) -> FloatArray:
        """(at, lo, hi) of every point (N, P, 3) [m], as :meth:`first` takes them over."""
        return np.stack([self.at, self.lo, self.hi], axis=-1)

    def follow(self, s_hat: FloatArray, cell: float) -> None:
        """Move, in place, the spans that ``s_hat`` (N, P) [m] left by more than δ = ANCHOR_SLACK·``cell``
        [m]: to ŝ, one anchor wide; or, for a point that moved back (against its last move) and whose
        old span and ŝ lie within SPAN_CELLS cells, to the span covering both."""
        delta = ANCHOR_SLACK * cell
        out = np.flatnonzero((s_hat < self.lo - delta) | (s_hat > self.hi + delta))
        if len(out) == 0:
            return
        at, lo, hi, last = (a.reshape(-1) for a in (self.at, self.lo, self.hi, self.sign))
        s = s_hat.reshape(-1)[out]
        sign = np.where(s > at[out], 1, -1).astype(np.int8)
        span_lo, span_hi = np.minimum(lo[out], s), np.maximum(hi[out], s)
        moved = (sign != -last[out]) | (span_hi - span_lo > SPAN_CELLS * cell)
        span_lo[moved] = span_hi[moved] = s[moved]
        lo[out], hi[out], at[out], last[out] = span_lo, span_hi, s, sign

    def narrow(self) -> bool:
        """Make every span one anchor wide again (at its last ŝ), in place, with no last move, so that
        the next :meth:`follow` moves it rather than widening it again; whether any was wider."""
        wide = self.hi > self.lo
        if not wide.any():
            return False
        self.lo[wide] = self.hi[wide] = self.at[wide]
        self.sign[wide] = 0
        return True

    def reach(self, cell: float) -> tuple[FloatArray, FloatArray]:
        """The stations (lo − δ, hi + δ) (N, P) [m] each point's bounds must hold for."""
        delta = ANCHOR_SLACK * cell
        return self.lo - delta, self.hi + delta


def _stacked(anchors: FloatArray, points: int) -> FloatArray | None:
    """An earlier plan's anchors as (M, P, 3) (at, lo, hi) [m]: as given, or (M, P) last ŝ with spans
    one anchor wide; None when they are not of ``points`` points or their spans are not ordered."""
    old = np.asarray(anchors, dtype=float)
    if old.ndim == 2:
        old = np.stack([old, old, old], axis=-1)
    if old.ndim != 3 or old.shape[1:] != (points, 3):
        return None
    if not np.all((old[..., 1] <= old[..., 0]) & (old[..., 0] <= old[..., 2])):
        return None
    return old
