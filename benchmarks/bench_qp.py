"""Benchmark of the cold (first) SQP QP: OSQP, as the planner used it, vs the dual active-set method.

The QP is either loaded from a pickle (``--pickle``: a dict with P (upper-triangular CSC), A (CSC),
l, u and names = [(block, row offset, row count)], as captured by the SQP's first iteration) or rebuilt
by planning ``--scenario`` (default: examples/straight_stopped_vehicle.toml, a 100 m straight road
with a stopped vehicle; N = 141 stations, 989 variables, 7334 rows) and capturing its first QP.

Reported, each over ``--repeat`` runs (median and min of the wall time; OSQP also its own run_time):
- ``osqp``: OSQP 1.x cold (setup + solve + polish) with the planner's settings (eps 1e-5, polishing,
  adaptive ρ, max_iter 10000); ``--variants`` adds a few other OSQP settings for comparison;
- ``active-set cold``: :class:`busplan.qp.problem.DualActiveSet` from scratch (K₀ factorisation included);
- ``active-set warm``: the same, started from the optimal active set (what later SQP iterations get).
Every answer is compared with a high-accuracy reference (OSQP eps 1e-9 + polishing, up to 10⁶
iterations): max |Δe_y| [m] and max constraint violation. ``--plan`` also plans the scenario with
both solvers (median of ``--repeat`` plans) and compares the paths.

Run: ``.venv/bin/python benchmarks/bench_qp.py [--pickle FILE | --scenario FILE] [--repeat R]
[--variants] [--plan]``. Target: the cold QP in ≤ 15 ms; a whole cold plan's QPs in a few ms each.
"""

from __future__ import annotations

import argparse
import pickle
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import osqp
import scipy.sparse as sp

from busplan.planning.plan import Plan
from busplan.planning.planner import plan
from busplan.planning.settings import PlannerSettings
from busplan.qp.problem import DualActiveSet, QPWorkspace
from busplan.world.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_SCENARIO = ROOT / "examples" / "straight_stopped_vehicle.toml"
PLANNER_OSQP: dict[str, Any] = {
    "verbose": False,
    "eps_abs": 1e-5,
    "eps_rel": 1e-5,
    "max_iter": 10000,
    "polishing": True,
    "warm_starting": True,
    "adaptive_rho": True,
}
VARIANTS: dict[str, dict[str, Any]] = {
    "osqp eps 1e-4": {"eps_abs": 1e-4, "eps_rel": 1e-4},
    "osqp rho 10 fixed": {"rho": 10.0, "adaptive_rho": False},
    "osqp scaling 0": {"scaling": 0},
}


@dataclass
class CapturedQP:
    """min ½xᵀPx s.t. lower ≤ Ax ≤ upper; e_y,0..N are the first N + 1 variables."""

    P: sp.csc_matrix
    A: sp.csc_matrix
    lower: np.ndarray
    upper: np.ndarray
    n_stations: int

    @property
    def ey(self) -> slice:
        return slice(0, self.n_stations + 1)


def load_pickle(path: Path) -> CapturedQP:
    with path.open("rb") as fh:
        d = pickle.load(fh)
    n_dyn = next(count for name, _, count in d["names"] if name == "dynamics")
    A = sp.csc_matrix(d["A"])
    A.sort_indices()
    return CapturedQP(sp.csc_matrix(d["P"]), A, np.asarray(d["l"]), np.asarray(d["u"]), n_dyn // 2)


def capture_first_qp(scenario_path: Path) -> CapturedQP:
    """Plan the scenario once and keep the values and bounds of its first QP."""
    captured: dict[str, Any] = {}
    original = QPWorkspace.solve

    def spy(
        self: QPWorkspace, values: np.ndarray, lower: np.ndarray, upper: np.ndarray, x_guess: Any = None
    ) -> Any:
        if not captured:
            captured.update(A=self.structure.matrix(values), l=lower.copy(), u=upper.copy(), P=self.P)
            captured["n"] = self.structure.offsets["start"] // 2
        return original(self, values, lower, upper, x_guess)

    QPWorkspace.solve = spy  # type: ignore[method-assign]
    try:
        plan(load_scenario(scenario_path))
    finally:
        QPWorkspace.solve = original  # type: ignore[method-assign]
    return CapturedQP(captured["P"], captured["A"], captured["l"], captured["u"], captured["n"])


def violation(qp: CapturedQP, x: np.ndarray) -> float:
    ax = qp.A @ x
    return float(max(np.max(qp.lower - ax), np.max(ax - qp.upper), 0.0))


def timed(fn: Callable[[], Any], repeat: int) -> tuple[np.ndarray, Any]:
    """Wall times [s] of ``repeat`` calls after one warm-up call, and the last call's result."""
    out = fn()
    times = np.empty(repeat)
    for k in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times[k] = time.perf_counter() - t0
    return times, out


def osqp_solve(qp: CapturedQP, settings: dict[str, Any]) -> Any:
    solver = osqp.OSQP()
    solver.setup(qp.P, np.zeros(qp.P.shape[0]), qp.A, qp.lower, qp.upper, **settings)
    return solver.solve()


def report(
    name: str,
    iters: int,
    times: np.ndarray,
    x: np.ndarray,
    qp: CapturedQP,
    x_ref: np.ndarray,
    extra: str = "",
) -> None:
    dey = float(np.max(np.abs(x[qp.ey] - x_ref[qp.ey])))
    print(
        f"{name:22s} {iters:6d} {1e3 * np.median(times):9.2f} {1e3 * np.min(times):8.2f}"
        f"   {dey:9.1e} {violation(qp, x):9.1e}  {extra}"
    )


def bench_qp(qp: CapturedQP, repeat: int, variants: bool) -> None:
    ref = osqp_solve(qp, {**PLANNER_OSQP, "eps_abs": 1e-9, "eps_rel": 1e-9, "max_iter": 1_000_000})
    x_ref = np.asarray(ref.x)
    print(
        f"QP: {qp.P.shape[0]} variables, {qp.A.shape[0]} rows, N = {qp.n_stations}; reference: OSQP eps 1e-9 "
        f"({ref.info.iter} iterations, {ref.info.status}, polish {ref.info.status_polish})"
    )
    print(
        f"{'method':22s} {'iter':>6s} {'median ms':>9s} {'min ms':>8s}   {'max|Δe_y|':>9s} {'violation':>9s}"
    )
    runs = {"osqp (planner)": PLANNER_OSQP}
    if variants:
        runs.update({k: {**PLANNER_OSQP, **v} for k, v in VARIANTS.items()})
    for name, settings in runs.items():

        def run(s: dict[str, Any] = settings) -> Any:
            return osqp_solve(qp, s)

        times, res = timed(run, repeat)
        extra = f"status {res.info.status}, OSQP run_time {1e3 * res.info.run_time:.1f} ms"
        report(name, int(res.info.iter), times, np.asarray(res.x), qp, x_ref, extra)
    das = DualActiveSet(qp.P, qp.A)
    data = np.asarray(qp.A.data, dtype=float)
    times, cold = timed(lambda: das.solve(data, qp.lower, qp.upper), repeat)
    report(
        "active-set cold", cold.iterations, times, cold.x, qp, x_ref, f"{len(cold.active_rows)} active rows"
    )
    prefer = (cold.active_rows, cold.active_sides)
    times, warm = timed(lambda: das.solve(data, qp.lower, qp.upper, prefer=prefer), repeat)
    report(
        "active-set warm", warm.iterations, times, warm.x, qp, x_ref, "started from the optimal active set"
    )


def bench_plan(scenario_path: Path, repeat: int) -> None:
    scenario = load_scenario(scenario_path)
    plans: dict[str, Plan] = {}
    print(f"\nplan of {scenario_path.name} (median of {repeat}):")
    for method in ("osqp", "active-set"):
        settings = PlannerSettings(qp_solver=method)
        times, p = timed(lambda settings=settings: plan(scenario, settings), repeat)
        plans[method] = p
        iters = ", ".join(f"{r.qp_iterations} ({1e3 * r.time_s:.1f} ms)" for r in p.iterations)
        print(
            f"  {method:10s} {p.status}: total {1e3 * np.median(times):7.1f} ms, "
            f"QP {1e3 * p.timing.solve_s:7.1f} ms; per SQP iteration: {iters}"
        )
    a, b = plans["osqp"].path, plans["active-set"].path
    if a is not None and b is not None:
        print(f"  path difference: {np.max(np.hypot(a.x - b.x, a.y - b.y)):.2e} m")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--pickle", type=Path, help="a captured QP (P, A, l, u, names)")
    ap.add_argument("--scenario", type=Path, default=DEFAULT_SCENARIO, help="scenario to rebuild the QP from")
    ap.add_argument("--repeat", type=int, default=15)
    ap.add_argument("--variants", action="store_true", help="also a few other OSQP settings")
    ap.add_argument("--plan", action="store_true", help="also plan the scenario with both solvers")
    args = ap.parse_args()
    qp = load_pickle(args.pickle) if args.pickle else capture_first_qp(args.scenario)
    bench_qp(qp, args.repeat, args.variants)
    if args.plan:
        bench_plan(args.scenario, args.repeat)


if __name__ == "__main__":
    main()
