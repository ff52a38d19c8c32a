"""Cold plans of the speed suite (``bench_suite.py``'s scenarios) by this checkout and another one,
alternated process by process, for comparisons on a machine whose speed drifts.

    .venv/bin/python benchmarks/bench_ab.py --other /path/to/other/checkout [--rounds 6] [--repeat 5]

``--other`` is a checkout of busplan (e.g. ``git worktree add /tmp/before <commit>``) whose ``src``
and ``benchmarks/bench_suite.py`` are used for the other side. Each round runs one process of this
checkout, then one of the other (``PYTHONPATH`` set to its ``src``); each process plans every
scenario once uncounted and then ``--repeat`` times. Reported per scenario, for each side: the
fastest plan of all rounds and the median of the rounds' medians [ms], and the fastest QP time. The
fastest plan is the figure least disturbed by other work on the machine; a difference smaller than
the spread between rounds is not one.

    .venv/bin/python benchmarks/bench_ab.py --other /path/to/other/checkout --qp [--rounds 6] [--repeat 5]

``--qp`` times the QPs alone: each process plans every scenario once more, keeping each QP the dual
active-set method was given (its matrix, bounds, preferred rows), then solves that sequence again,
once uncounted and ``--repeat`` times, with solvers of the same patterns kept between the repeats
(as the repeated plans keep theirs), reporting the fastest and the median sequence [ms] and the
dual steps of each QP (the last repeat's).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def scenes(root: Path) -> Iterator[tuple[str, Any, Any]]:
    """(name, scenario, settings) of every suite scenario of checkout ``root`` (imported from
    PYTHONPATH), each after one uncounted plan (the compiled kernels and the scene's memo)."""
    sys.path.insert(0, str(root / "benchmarks"))
    import bench_suite
    import busplan
    from busplan.planning.planner import resolve_settings
    from busplan.world.scenario import load_scenario

    m = bench_suite._examples()
    with tempfile.TemporaryDirectory() as tmp:
        for name, _what, preset, before, make in bench_suite.suite():
            m.PRESET, m.BEFORE = preset, before
            path = Path(tmp) / f"{name}.toml"
            path.write_text(make(m), encoding="utf-8")
            sc = load_scenario(path)
            cfg = resolve_settings(sc, None)
            busplan.plan(sc, cfg)
            yield name, sc, cfg


def inner(root: Path, repeat: int) -> dict[str, tuple[list[float], list[float]]]:
    """Plan every suite scenario of checkout ``root`` (imported from PYTHONPATH): times [s] and QP times."""
    import busplan

    out: dict[str, tuple[list[float], list[float]]] = {}
    for name, sc, cfg in scenes(root):
        times, solves = [], []
        for _ in range(repeat):
            t0 = time.perf_counter()
            p = busplan.plan(sc, cfg)
            times.append(time.perf_counter() - t0)
            solves.append(p.timing.solve_s)
        out[name] = (times, solves)
    return out


def qp_inner(root: Path, repeat: int) -> dict[str, tuple[list[float], list[int]]]:
    """The QP sequence of every suite scenario's cold plan (checkout ``root``, imported from
    PYTHONPATH), solved again once uncounted and then ``repeat`` times by solvers of the same
    matrices (kept between the repeats, as the repeated plans keep theirs): times [s] and the last
    repeat's dual steps per QP."""
    import scipy.sparse as sp

    import busplan
    from busplan.qp.active_set import DualActiveSet

    calls: list[tuple[DualActiveSet, tuple[Any, ...], dict[str, Any]]] = []
    solve = DualActiveSet.solve

    def recording_solve(self: Any, data: Any, lower: Any, upper: Any, q: Any = None, **kw: Any) -> Any:
        kept = {k: v for k, v in kw.items() if k in ("prefer", "max_iter", "tolerance")}
        calls.append((self, (data.copy(), lower.copy(), upper.copy(), q), kept))
        return solve(self, data, lower, upper, q, **kw)

    def twin(dual: DualActiveSet) -> DualActiveSet:
        """A new solver of the same QP pattern (its P's upper triangle and A's pattern)."""
        P = sp.triu(dual.P_full, format="csc")
        ones = np.ones(len(dual._indices))
        pattern = sp.csc_matrix((ones, dual._indices, dual._indptr), shape=(dual.m, dual.n))
        return DualActiveSet(P, pattern, dual.tolerance)

    out: dict[str, tuple[list[float], list[int]]] = {}
    for name, sc, cfg in scenes(root):
        DualActiveSet.solve = recording_solve  # type: ignore[method-assign]
        calls.clear()
        try:
            busplan.plan(sc, cfg)
        finally:
            DualActiveSet.solve = solve  # type: ignore[method-assign]
        twins = {id(d): twin(d) for d, _, _ in calls}
        times: list[float] = []
        steps: list[int] = []
        for k in range(repeat + 1):
            t0 = time.perf_counter()
            steps = [twins[id(d)].solve(*args, **kw).iterations for d, args, kw in calls]
            if k:
                times.append(time.perf_counter() - t0)
        out[name] = (times, steps)
    return out


def side(root: Path, repeat: int, qp: bool = False) -> dict[str, Any]:
    """One process of checkout ``root`` running :func:`inner` (:func:`qp_inner` with ``qp``)."""
    env = dict(os.environ, PYTHONPATH=str(root / "src"))
    res = subprocess.run(
        [sys.executable, __file__, "--inner", str(root), "--repeat", str(repeat)] + (["--qp"] if qp else []),
        check=True, capture_output=True, text=True, env=env,
    )  # fmt: skip
    return json.loads(res.stdout.strip().splitlines()[-1])


def summary(runs: list[dict[str, Any]], name: str) -> tuple[float, float, float]:
    """(fastest plan, median of the rounds' medians, fastest QP) [ms] of one scenario."""
    fastest = min(min(r[name][0]) for r in runs)
    median = statistics.median(statistics.median(r[name][0]) for r in runs)
    qp = min(min(r[name][1]) for r in runs)
    return 1e3 * fastest, 1e3 * median, 1e3 * qp


def main() -> None:
    """Alternate the two sides and print the table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--other", type=Path, help="the other checkout")
    ap.add_argument("--rounds", type=int, default=6)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--qp", action="store_true", help="time the cold plans' QP sequences alone")
    ap.add_argument("--inner", type=Path, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.inner is not None:
        print(json.dumps(qp_inner(args.inner, args.repeat) if args.qp else inner(args.inner, args.repeat)))
        return
    if args.other is None or not (args.other / "src" / "busplan").is_dir():
        ap.error(f"--other must be a busplan checkout (with src/busplan), got {args.other}")
    this, other = [], []
    for _ in range(args.rounds):
        this.append(side(ROOT, args.repeat, args.qp))
        other.append(side(args.other, args.repeat, args.qp))
    if args.qp:
        qp_table(this, other, args.rounds, args.repeat)
        return
    print(f"{args.rounds} rounds of {args.repeat} cold plans per scenario, alternated process by process")
    header = "| scenario | this: fastest / median [ms] | other: fastest / median [ms] |"
    print(header + " QP fastest [ms]: this / other |")
    print("|---|---|---|---|")
    rows = []
    for name in this[0]:
        a, b = summary(this, name), summary(other, name)
        rows.append((a, b))
        print(f"| {name} | {a[0]:.1f} / {a[1]:.1f} | {b[0]:.1f} / {b[1]:.1f} | {a[2]:.1f} / {b[2]:.1f} |")
    med = [statistics.median(r[k][j] for r in rows) for k in (0, 1) for j in (0, 1)]
    fast, mid = f"**{med[0]:.1f}** / {med[1]:.1f}", f"**{med[2]:.1f}** / {med[3]:.1f}"
    print(f"| **median over the suite** | {fast} | {mid} | |")


def qp_table(this: list[dict[str, Any]], other: list[dict[str, Any]], rounds: int, repeat: int) -> None:
    """The ``--qp`` table: per scenario, each side's fastest and median QP sequence [ms] and dual steps."""
    print(f"{rounds} rounds of {repeat} replays of each cold plan's QPs, alternated process by process")
    print("| scenario | this: fastest / median [ms] | other: fastest / median [ms] |", end="")
    print(" dual steps per QP: this / other |")
    print("|---|---|---|---|")
    total = [0.0, 0.0]
    for name in this[0]:
        cells = []
        for k, runs in enumerate((this, other)):
            fastest = 1e3 * min(min(r[name][0]) for r in runs)
            median = 1e3 * statistics.median(statistics.median(r[name][0]) for r in runs)
            total[k] += median
            cells.append(f"{fastest:.2f} / {median:.2f}")
        steps = f"{this[-1][name][1]} / {other[-1][name][1]}"
        print(f"| {name} | {cells[0]} | {cells[1]} | {steps} |")
    print(f"| **sum of the medians** | **{total[0]:.1f}** | **{total[1]:.1f}** | |")


if __name__ == "__main__":
    main()
