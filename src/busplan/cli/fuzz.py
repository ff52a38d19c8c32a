"""The ``busplan fuzz`` command: plan many random scenarios and check the planner's invariants.

:func:`register` adds it to the typer app (:mod:`busplan.cli.app`). Exit
status: 0 when no invariant was violated, 1 when some were (the report lists them, each with a
replayable scenario file), 2 for a user error (e.g. an unwritable ``--out``).
"""

from __future__ import annotations

import shlex
import sys
import time
from collections import Counter
from pathlib import Path
from typing import Annotated

import typer

from busplan.cli.common import nonempty_path


def register(app: typer.Typer) -> None:
    """Add the ``fuzz`` command to ``app`` (once: a second call changes nothing)."""
    if not any(c.name == "fuzz" for c in app.registered_commands):
        app.command("fuzz")(fuzz)


def fuzz(
    n: Annotated[int, typer.Option("--n", min=1, help="number of scenarios to plan")] = 100,
    seed: Annotated[
        int, typer.Option("--seed", min=0, help="campaign seed (case i is reproducible alone)")
    ] = 0,
    out: Annotated[
        Path,
        typer.Option(
            "--out",
            metavar="DIR",
            help="directory for report.json, report.md, case files",
            parser=nonempty_path,
        ),
    ] = Path("results/fuzz"),
    workers: Annotated[int, typer.Option("--workers", min=1, help="planning processes")] = 1,
    quiet: Annotated[bool, typer.Option("--quiet", help="no progress lines on stderr")] = False,
    witness_budget: Annotated[
        float,
        typer.Option(
            "--witness-budget",
            min=0.0,
            metavar="SECONDS",
            help="search every refusal for a safe path this long (0: no search)",
        ),
    ] = 5.0,
    vehicle: Annotated[
        str | None,
        typer.Option(
            "--vehicle",
            metavar="PRESET",
            help="plan every scenario for this bus preset (e.g. articulated-18m)",
        ),
    ] = None,
) -> None:
    """Plan N random but plausible scenarios and check the invariants with the Cartesian judge.

    Writes DIR/report.json, DIR/report.md, DIR/cases.jsonl and DIR/case-NNNNNN.json (the scenario of
    every violation and of the slowest plans: replay with `busplan plan DIR/case-NNNNNN.json`).
    Every refusal is searched by the witness search (--witness-budget seconds at most); a witness
    found is a false refusal, a violation. --vehicle plans every scenario for one bus preset (the
    witness search models a rigid bus: an articulated bus's refusals are not searched).
    Exit 0 if no invariant was violated, 1 otherwise, 2 for invalid options or an unwritable DIR."""
    from busplan.cli.common import fail, user_errors
    from busplan.tools.fuzz import run_campaign, summary_line

    if out.exists() and not out.is_dir():
        fail(f"{out}: exists and is not a directory; --out needs a directory")
    last = [0.0]

    def progress(done: int, total: int, counts: Counter[str], violations: int, wall: float) -> None:
        now = time.monotonic()
        if quiet or (done < total and now - last[0] < 5.0):
            return
        last[0] = now
        print(summary_line(done, total, counts, violations, wall), file=sys.stderr, flush=True)

    command = "busplan " + shlex.join(["fuzz", "--n", str(n), "--seed", str(seed), "--out", str(out)])
    if workers > 1:
        command += f" --workers {workers}"
    command += f" --witness-budget {witness_budget:g}"
    if vehicle is not None:
        command += f" --vehicle {vehicle}"
    with user_errors():
        if vehicle is not None:
            from busplan.core.vehicle import vehicle_preset

            vehicle_preset(vehicle)  # an unknown preset is bad input (exit 2), before any case runs
        report = run_campaign(
            n, seed, out, workers=workers, progress=progress, command=command, witness_budget=witness_budget,
            vehicle=vehicle,
        )  # fmt: skip
    counts = ", ".join(f"{k} {v}" for k, v in report["status_counts"].items())
    typer.echo(f"{report['cases_run']} scenarios: {counts}")
    typer.echo(
        f"false solved {report['false_solved']}, false refusals {report['false_refusals']} of "
        f"{report['refusals_searched']} refusals searched, crashes {report['crashes']}, time-limit overruns "
        f"{report['time_limit_overruns']} of {report['time_limited_cases']}, violations "
        f"{len(report['violations'])}"
    )
    typer.echo(f"wrote {out / 'report.json'} and {out / 'report.md'}")
    if report["violations"]:
        raise typer.Exit(1)
