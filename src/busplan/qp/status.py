"""The outcome of one QP solve, as a type: OSQP's statuses, and those of busplan's own solver."""

from __future__ import annotations

from enum import StrEnum


class QPStatus(StrEnum):
    """What a QP solve ended with. The values are OSQP's own status strings (the active-set method
    uses the same words), plus :attr:`NUMERICAL_FAILURE` and :attr:`UNPROVEN` of busplan's solver."""

    SOLVED = "solved"
    SOLVED_INACCURATE = "solved inaccurate"
    PRIMAL_INFEASIBLE = "primal infeasible"
    PRIMAL_INFEASIBLE_INACCURATE = "primal infeasible inaccurate"
    DUAL_INFEASIBLE = "dual infeasible"
    DUAL_INFEASIBLE_INACCURATE = "dual infeasible inaccurate"
    MAX_ITERATIONS = "maximum iterations reached"
    TIME_LIMIT = "run time limit reached"
    NON_CONVEX = "problem non convex"
    INTERRUPTED = "interrupted"
    UNSOLVED = "unsolved"
    #: the active-set method lost its way (a degenerate start set, or rounding); retried or handed on
    NUMERICAL_FAILURE = "numerical failure"
    #: infeasible twice by the active-set method, without a certificate that holds, and not decided by
    #: OSQP within its budget (busplan.qp.problem.UNPROVEN_OSQP_ITERATIONS)
    UNPROVEN = "infeasibility unproven"

    @property
    def solved(self) -> bool:
        """A solution was found (possibly to OSQP's looser tolerance)."""
        return self in (QPStatus.SOLVED, QPStatus.SOLVED_INACCURATE)

    @property
    def infeasible(self) -> bool:
        """The solver declared the QP (primal or dual) infeasible."""
        return self in (
            QPStatus.PRIMAL_INFEASIBLE,
            QPStatus.PRIMAL_INFEASIBLE_INACCURATE,
            QPStatus.DUAL_INFEASIBLE,
            QPStatus.DUAL_INFEASIBLE_INACCURATE,
        )

    @classmethod
    def of(cls, text: str) -> QPStatus:
        """The status named by a solver's string; an unknown string is :attr:`UNSOLVED`."""
        try:
            return cls(text)
        except ValueError:
            return cls.UNSOLVED
