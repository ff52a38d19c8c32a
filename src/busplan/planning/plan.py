"""The result of planning: status, path, verdict, iteration history, timings, and the plan file.

The plan file format ``busplan-plan/1`` is documented in docs/plan-format.md; other tools read it, so
its keys are a contract.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any

import numpy as np
from numpy.typing import NDArray

from busplan.core.model import Rollout
from busplan.core.vehicle import ArticulatedBus, Vehicle
from busplan.judge.verify import Verdict
from busplan.qp.problem import ActiveRows
from busplan.qp.status import QPStatus

PLAN_FORMAT = "busplan-plan/1"


class PlanStatus(StrEnum):
    """solved: judged safe in the Cartesian frame (converged SQP, or the global step's path).
    infeasible: no safe path found: a QP had no solution along the reference (the message says where
    and which constraint) and, where it applies, the global step found none either (the diagnosis
    says what it searched); a bounded search's word, not a proof about the street. not_converged:
    iteration or time limit reached (the path is the best iterate and is not verified as safe), or
    a time limit that left the global step no time to decide. unsafe: converged, but the judge found
    contact (the message says where)."""

    SOLVED = "solved"
    INFEASIBLE = "infeasible"
    NOT_CONVERGED = "not_converged"
    UNSAFE = "unsafe"


@dataclass(frozen=True)
class IterationRecord:
    """One SQP iteration: max change of e_y [m] and e_ψ [rad] against the linearisation reference,
    QP cost, the QP solver's status and iterations (active-set method or OSQP, whichever answered),
    and the wall time of the whole iteration [s]."""

    max_change_lateral: float
    max_change_heading: float
    cost: float
    qp_status: QPStatus
    qp_iterations: int
    time_s: float

    def to_dict(self) -> dict[str, Any]:
        """The record as an entry of a plan file's ``iterations``; NaN or inf become null."""
        return {
            "max_change_lateral": _num(self.max_change_lateral),
            "max_change_heading": _num(self.max_change_heading),
            "cost": _num(self.cost),
            "qp_status": str(self.qp_status),
            "qp_iterations": self.qp_iterations,
            "time_s": _num(self.time_s),
        }


@dataclass(frozen=True)
class Timing:
    """Wall time [s]: total, and the split into geometry (rollouts, projections, corridors),
    assembly (QP values and bounds) and solve (the QP solver: active-set method, and OSQP where used)."""

    total_s: float = 0.0
    geometry_s: float = 0.0
    assembly_s: float = 0.0
    solve_s: float = 0.0

    def to_dict(self) -> dict[str, float | None]:
        """The four times by field name [s], as a plan file's ``timing``; NaN or inf become null."""
        return {k: _num(v) for k, v in self.__dict__.items()}


@dataclass(frozen=True)
class Diagnosis:
    """Where and why there is no safe path: constraint kind, station range [m] and a sentence."""

    kind: str
    s_from: float
    s_to: float
    text: str


@dataclass(frozen=True)
class Plan:
    """A planned path and everything known about it.

    ``path`` is the nonlinear model rolled out with the planned curvature (exactly drivable);
    ``verdict`` is the Cartesian judge's measurement of it (None when it was not judged, e.g. after a
    time limit); ``iterates`` holds the rolled-out path of every SQP iteration (for figures).
    """

    status: PlanStatus
    message: str
    scenario: str
    bus: Vehicle
    path: Rollout | None
    verdict: Verdict | None
    iterations: tuple[IterationRecord, ...]
    timing: Timing
    diagnosis: tuple[Diagnosis, ...] = ()
    iterates: tuple[Rollout, ...] = field(default=(), repr=False)
    verified: bool = False
    #: the active constraints of the last QP (by meaning, not row number), to warm-start a replan
    active_set: ActiveRows | None = field(default=None, repr=False)
    #: the SQP's trust radius at the end [m] (∞ unless it had to damp an oscillation), for a replan
    trust_radius: float = field(default=math.inf, repr=False)
    #: where each body point read its corridor bounds at the last iteration: its last ŝ and the span
    #: of stations its bounds held for, (N, P, 3) [m] (``busplan.planning.anchors``), for a replan
    anchors: NDArray[np.float64] | None = field(default=None, repr=False)

    @property
    def solved(self) -> bool:
        """Whether the status is solved (converged and judged safe)."""
        return self.status is PlanStatus.SOLVED

    def to_dict(self) -> dict[str, Any]:
        """The plan file content (format busplan-plan/1); no NaN or inf ever appears in it."""
        path: dict[str, list[float | None]] = {
            k: [] for k in ("s", "x", "y", "heading", "curvature", "lateral_offset", "heading_error")
        }
        if self.path is not None:
            p = self.path
            for key, arr in (
                ("s", p.s),
                ("x", p.x),
                ("y", p.y),
                ("heading", p.heading),
                ("curvature", p.curvature),
                ("lateral_offset", p.e_y),
                ("heading_error", p.e_psi),
            ):
                path[key] = [_num(v, 9) for v in arr]
            if isinstance(self.bus, ArticulatedBus) and p.articulation is not None:
                rx, ry, rh = self.bus.rear_axle_pose(p.x, p.y, p.heading, p.articulation)
                for key, arr in (
                    ("articulation_angle", p.articulation),
                    ("rear_x", rx),
                    ("rear_y", ry),
                    ("rear_heading", rh),
                ):
                    path[key] = [_num(v, 9) for v in arr]
        out: dict[str, Any] = {
            "format": PLAN_FORMAT,
            "scenario": self.scenario,
            "status": self.status.value,
            "message": self.message,
            "vehicle": self.bus.as_dict(),
            "path": path,
            "verdict": self.verdict.to_dict() if self.verdict is not None else None,
            "iterations": [it.to_dict() for it in self.iterations],
            "timing": self.timing.to_dict(),
        }
        if self.verdict is not None and self.verdict.stop is not None:
            out["stop"] = {
                "station": _num(self.path.s[self.verdict.stop.index]) if self.path is not None else None
            }
            out["stop"].update(self.verdict.stop.to_dict())
        if len(self.iterates) > 1:  # the SQP's iterates before the last (which is the path)
            out["iterates"] = [
                {"x": [_num(v, 3) for v in it.x], "y": [_num(v, 3) for v in it.y]}
                for it in self.iterates[:-1]
            ]
        if self.diagnosis:
            out["diagnosis"] = [
                {"kind": d.kind, "s_from": _num(d.s_from), "s_to": _num(d.s_to), "text": d.text}
                for d in self.diagnosis
            ]
        return out


def _num(v: float, digits: int = 6) -> float | None:
    """A JSON-safe number: rounded; NaN or inf (never produced for a path) become null."""
    f = float(v)
    if not math.isfinite(f):
        return None
    return round(f, digits)
