"""Plan every turning route `busplan routes` lists for the bundled Karlsruhe Lanelet2 map, for
citybus-12m, and search every refusal with the witness search.

    .venv/bin/python benchmarks/karlsruhe_routes.py [--budget 30] [--out results/karlsruhe-routes.json]

Prints the markdown table of docs/maps.md ("Every listed route") and writes the rows as JSON. A
route the import refuses (the bus does not fit aligned at its start) is listed with the import's
reason; for a route the planner refuses, the witness search runs for --budget seconds (0: none): a
witness found is a false refusal.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import busplan
from busplan.maps.errors import MapError
from busplan.maps.lanelet2 import Lanelet2Map
from busplan.maps.routes import RouteSearch, candidate_routes
from busplan.maps.settings import ImportSettings
from busplan.tools.witness import find_witness

MAP = Path(__file__).resolve().parents[1] / "tests" / "data" / "maps" / "lanelet2_mapping_example.osm"


def main() -> None:
    """Plan, search and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--budget", type=float, default=30.0, help="witness search per refusal [s] (0: none)")
    parser.add_argument("--out", type=Path, default=Path("results/karlsruhe-routes.json"))
    parser.add_argument("--table", action="store_true", help="only print the table of an earlier --out")
    args = parser.parse_args()
    if not args.budget >= 0:
        parser.error(f"--budget must be a number of seconds ≥ 0, got {args.budget}")
    if args.table:
        print(table(json.loads(args.out.read_text(encoding="utf-8"))))
        return
    busplan.warm_up()
    lmap = Lanelet2Map.load(MAP, origin=(49.0, 8.4))
    rows = []
    for i, cand in enumerate(candidate_routes(lmap, RouteSearch(limit=1000))):
        row: dict[str, object] = {"n": i + 1, "turn": round(cand.turn), "route": cand.route.label()}
        try:
            _, scenario, _ = lmap.build(cand.route, ImportSettings())
        except MapError as exc:
            row.update(status="not imported", note=str(exc).split(": ", 2)[-1][:90])
            rows.append(row)
            continue
        t0 = time.perf_counter()
        plan = busplan.plan(scenario)
        row.update(status=plan.status.value, plan_s=round(time.perf_counter() - t0, 3))
        row["clearance"] = round(plan.verdict.min_clearance, 3) if plan.verdict is not None else None
        row["how"] = (
            "search"
            if "by the search" in plan.message
            else "guide"
            if "guide line" in plan.message
            else "SQP"
        )
        if not plan.solved and args.budget > 0:
            report = find_witness(scenario, args.budget)
            row.update(witness="found" if report.found else "none", witness_s=round(report.result.elapsed, 1))
        rows.append(row)
        print(row, flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(rows, indent=1), encoding="utf-8")
    print(table(rows))


def table(rows: list[dict[str, object]]) -> str:
    """The markdown table of the rows."""
    lines = [
        "| # | turn | lanelets (`--route`) | status | found by | clearance [m] | witness search |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        route = f"`{r['route']}`" if len(str(r["route"])) <= 60 else f"`{str(r['route'])[:57]}…`"
        if r["status"] == "not imported":
            why = "not imported: the bus does not fit aligned at the start"
            lines.append(f"| {r['n']} | {r['turn']:+}° | {route} | {why} | — | — | — |")
            continue
        solved = r["status"] == "solved"
        clear = f"{r['clearance']:.3f}" if solved else "—"
        witness = "—" if "witness" not in r else f"{r['witness']} ({r['witness_s']} s)"
        how = r["how"] if solved else "—"
        lines.append(f"| {r['n']} | {r['turn']:+}° | {route} | {r['status']} | {how} | {clear} | {witness} |")
    return "\n".join(lines)


if __name__ == "__main__":
    main()
