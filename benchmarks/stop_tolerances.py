"""The bundled bus stops with tighter windows than their own (docs/bus-stops.md): each stop, bus
and window planned once after a plan that is not counted, with its status, SQP iterations, plan
time and the judge's docking measures. Run:
``.venv/bin/python benchmarks/stop_tolerances.py [--vehicles citybus-12m articulated-18m]``.

A refusal here is the planner's; it is not searched by the witness (which knows no stop).
"""

from __future__ import annotations

import argparse
import copy
import time
import tomllib
from pathlib import Path
from typing import Any

import busplan
from busplan.world.scenario import scenario_from_dict

STOPS = Path(__file__).resolve().parents[1] / "examples" / "stops"

#: The windows tried: the example's own, then a tighter door position, heading or gap.
CHANGES: tuple[dict[str, Any], ...] = (
    {},
    {"position_tolerance": 0.01},
    {"position_tolerance": 0.002},
    {"heading_tolerance": 0.00175},
    {"gap": [0.0, 0.03]},
    {"gap": [0.0, 0.02]},
)


def row(name: str, vehicle: str, change: dict[str, Any]) -> str:
    """One markdown row: the stop, bus and window, and the plan's outcome."""
    doc = tomllib.loads((STOPS / f"{name}.toml").read_text(encoding="utf-8"))
    doc["vehicle"] = {"preset": vehicle}
    doc["stop"].update(copy.deepcopy(change))
    sc = scenario_from_dict(doc)
    busplan.plan(sc)  # not counted: the labelled space and the QP pattern are built once
    t0 = time.perf_counter()
    p = busplan.plan(sc)
    ms = 1e3 * (time.perf_counter() - t0)
    window = ", ".join(f"{k} {v}" for k, v in change.items()) or "the example's"
    m = p.verdict.stop if p.verdict is not None else None
    if p.solved and m is not None:
        gaps = ", ".join(f"{100 * g:.1f}" for g in m.gaps)
        docked = f"{gaps} | {1e3 * m.position_error:+.1f} | {1e3 * m.heading_error:+.2f}"
    else:
        docked = f"{p.message[:70]} | – | –"
    return f"| {name} | {vehicle} | {window} | {p.status.value} | {len(p.iterations)} | {ms:.0f} | {docked} |"


def main() -> None:
    """Plan every stop, bus and window; print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vehicles", nargs="*", default=["citybus-12m", "articulated-18m"])
    args = parser.parse_args()
    busplan.warm_up()
    print(
        "| stop | bus | window | status | SQP its | plan [ms] | door gaps [cm] "
        "| front door along the kerb [mm] | heading [mrad] |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for name in ("kerbside_stop", "layby_stop", "curved_stop"):
        for vehicle in args.vehicles:
            for change in CHANGES:
                print(row(name, vehicle, change), flush=True)


if __name__ == "__main__":
    main()
