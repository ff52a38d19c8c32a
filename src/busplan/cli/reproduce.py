"""``busplan reproduce``: the paper's four results, side by side with the paper's numbers."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from busplan.cli.common import nonempty_path


def table(results: dict[str, dict[str, Any]]) -> str:
    """The paper-vs-ours table (Markdown) of a results.json."""
    u, t, tp, sq = results["u_road"], results["turn"], results["tight_passage"], results["sqp_convergence"]
    rows = [
        ("U-road: front-right corner to road limit, Lima 2017 [m]", u["paper"]["lima2017"],
         u["lima2017_min_corner_distance"]),
        ("U-road: front-right corner to road limit, arc-circle [m]", u["paper"]["arc_circle"],
         u["arc_circle_min_corner_distance"]),
    ]  # fmt: skip
    for key, label in (("none", "neither"), ("wheelbase", "wheelbase constraint"),
                       ("wheelbase_overhang", "wheelbase constraint + overhang cost")):  # fmt: skip
        rows.append((f"turn, {label}: max body exit [m]", t["paper"][key][0], t[key]["max_exit"]))
        rows.append((f"turn, {label}: swept area outside the lane [m²]", t["paper"][key][1],
                     t[key]["swept_area_outside"]))  # fmt: skip
    rows += [
        ("turn: closed-form steady-turn overhang exit (Lima 2017) [m]", "—",
         t["closed_form"]["overhang_exit"]),
        ("tight passage with three labels", "solved", tp["with_sweepable"]),
        ("tight passage with binary labelling", "infeasible", tp["binary_labelling"]),
        ("tight passage: clearance / max overhang exit [m]", "—",
         f"{tp['min_clearance']} / {tp['max_overhang_exit']}"),
        ("SQP iterations to convergence", sq["paper"]["iterations"], sq["iterations"]),
        ("front-right corner inside the van per iterate [m]", "> 0 early, 0 last",
         ", ".join(str(v) for v in sq["front_right_corner_penetration"])),
    ]  # fmt: skip
    lines = ["| result | paper | busplan |", "|---|---|---|"]
    lines += [f"| {a} | {b} | {c} |" for a, b, c in rows]
    return "\n".join(lines) + "\n"


def register(app: typer.Typer) -> None:
    """Add the ``reproduce`` command to ``app``."""

    @app.command()
    def reproduce(
        out: Annotated[
            Path, typer.Option("--out", metavar="DIR", help="output directory", parser=nonempty_path)
        ] = Path("results"),
    ) -> None:
        """Reproduce the paper's results: DIR/results.json, DIR/table.md and figures (PNG and SVG)."""
        from busplan.cli.common import user_errors
        from busplan.io.files import atomic_write, write_json
        from busplan.tools.reproduce import public, run_all
        from busplan.viz.plotting import save_figure
        from busplan.viz.reproduce_figures import FIGURES

        with user_errors():
            out.mkdir(parents=True, exist_ok=True)
            results = run_all(lambda msg: typer.echo(f"  {msg}", err=True))
            for name, make in FIGURES.items():
                typer.echo(f"  figure: {name}", err=True)
                fig = make(results[name])
                for ext in ("png", "svg"):
                    save_figure(fig, out / f"reproduce_{name}.{ext}")
            data = public(results)
            write_json(out / "results.json", data)
            text = table(data)
            encoded = text.encode("utf-8")
            atomic_write(out / "table.md", lambda fh: fh.write(encoded))
        typer.echo(text)
        typer.echo(f"wrote {out / 'results.json'}, {out / 'table.md'} and the figures in {out}")
