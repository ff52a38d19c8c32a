"""Figures of the reproduction (paper Figs. 6–10 styled: regions red/yellow/green, body footprints,
wheelbase, reference dashed)."""

from __future__ import annotations

from typing import Any

import numpy as np
from matplotlib import colormaps
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from busplan.core.model import body_to_cartesian
from busplan.judge.verify import interpolate_poses
from busplan.planning.plan import Plan
from busplan.tools.reproduce import EXAMPLES, TURN_RUNS, corner_track
from busplan.viz.plan_figure import figure_plan
from busplan.viz.plotting import BUS_COLOUR, draw_bus, draw_reference, draw_regions
from busplan.world.scenario import Scenario, load_scenario


def _footprints(ax: Any, sc: Scenario, p: Plan, every: float = 3.0, colour: str = BUS_COLOUR) -> None:
    if p.path is None:
        return
    x, y, th, dist, _ = interpolate_poses(p.path.x, p.path.y, p.path.heading, 0.1)
    for k in np.unique(np.searchsorted(dist, np.arange(0.0, dist[-1], every))):
        draw_bus(ax, sc.bus, x[k], y[k], th[k], color=colour, alpha=0.12, linewidth=0.4)
    fr = body_to_cartesian(x, y, th, np.array([sc.bus.front]), np.array([-sc.bus.half_width]))[:, 0]
    ax.plot(fr[:, 0], fr[:, 1], color=colour, linewidth=1.0)


def _frame(ax: Any, sc: Scenario, title: str) -> None:
    draw_regions(ax, sc)
    draw_reference(ax, sc.reference)
    b = np.array([r.polygon.bounds for r in sc.regions])
    ax.set_xlim(b[:, 0].min(), b[:, 2].max())
    ax.set_ylim(b[:, 1].min(), b[:, 3].max())
    ax.set_aspect("equal", adjustable="box")
    ax.set_title(title, fontsize=9)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")


def figure_u_road(result: dict[str, Any]) -> Figure:
    """Figs. 6–7: both plans on the U-road, and the front-right corner's distance to the road limit."""
    sc = load_scenario(EXAMPLES / "u_road.toml")
    fig = Figure(figsize=(12, 8), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, 2, height_ratios=[2.2, 1.0])
    plans = result["_plans"]
    colours = {"lima2017": "#b35806", "arc_circle": BUS_COLOUR}
    for ax, key, label in zip(axes[0], ("lima2017", "arc_circle"), ("Lima 2017", "arc-circle"), strict=True):
        _frame(ax, sc, f"{label}: min front-right corner distance {result[f'{key}_min_corner_distance']} m")
        _footprints(ax, sc, plans[key], colour=colours[key])
    gs = axes[1, 0].get_gridspec()
    for a in axes[1]:
        a.remove()
    ax = fig.add_subplot(gs[1, :])
    for key, label in (("lima2017", "Lima 2017"), ("arc_circle", "arc-circle")):
        p = plans[key]
        if p.path is not None:
            tr = corner_track(sc, p.path)
            ax.plot(tr.s, tr.distance, color=colours[key], label=label)
    ax.axhline(0.0, color="black", linewidth=0.8)
    ax.set_xlabel("station of the front-right corner ŝ [m]")
    ax.set_ylabel("distance to the road limit [m]")
    ax.set_ylim(-0.1, 1.5)
    ax.legend(fontsize=8)
    return fig


def figure_turn(result: dict[str, Any]) -> Figure:
    """Fig. 8: the three set-ups side by side, with the maximum exit and the swept area."""
    sc = load_scenario(EXAMPLES / "turn.toml")
    fig = Figure(figsize=(15, 5.5), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 3)
    titles = {"none": "no wheelbase constraint, no overhang cost", "wheelbase": "wheelbase constraint",
              "wheelbase_overhang": "wheelbase constraint + overhang cost"}  # fmt: skip
    for ax, key in zip(axes, TURN_RUNS, strict=True):
        r = result[key]
        _frame(
            ax, sc, f"{titles[key]}\nmax exit {r['max_exit']} m, swept outside {r['swept_area_outside']} m²"
        )
        _footprints(ax, sc, result["_plans"][key])
        ax.set_xlim(10, 60)
        ax.set_ylim(-8, 40)
    return fig


def figure_sqp(result: dict[str, Any]) -> Figure:
    """Fig. 10: the front-right corner's track at every SQP iteration near the parked van."""
    sc = load_scenario(EXAMPLES / "sqp_convergence.toml")
    p: Plan = result["_plans"]["plan"]
    fig = Figure(figsize=(12, 6), layout="constrained")
    FigureCanvasAgg(fig)
    ax, ax_p = fig.subplots(1, 2, width_ratios=[1.6, 1.0])
    _frame(ax, sc, "front-right corner track per SQP iteration")
    n = len(p.iterates)
    for k, it in enumerate(p.iterates):
        x, y, th, _, _ = interpolate_poses(it.x, it.y, it.heading, 0.1)
        fr = body_to_cartesian(x, y, th, np.array([sc.bus.front]), np.array([-sc.bus.half_width]))[:, 0]
        colour = colormaps["viridis"](k / max(n - 1, 1))
        ax.plot(fr[:, 0], fr[:, 1], color=colour, linewidth=1.0, label=f"iteration {k + 1}")
    van = next(r for r in sc.regions if r.label.value == "obstacle").polygon
    x0, y0, x1, y1 = van.bounds
    ax.set_xlim(x0 - 6, x1 + 6)
    ax.set_ylim(y0 - 6, y1 + 6)
    ax.legend(fontsize=7)
    pens = result["front_right_corner_penetration"]
    ax_p.bar(np.arange(1, len(pens) + 1), pens, color=BUS_COLOUR)
    ax_p.set_xlabel("SQP iteration")
    ax_p.set_ylabel("front-right corner inside the van [m] (judge)")
    ax_p.set_title(f"converged at iteration {result['iterations']}", fontsize=9)
    return fig


def figure_tight(result: dict[str, Any]) -> Figure:
    """Fig. 9: the tight passage planned with three labels."""
    sc = load_scenario(EXAMPLES / "tight_passage.toml")
    return figure_plan(sc, result["_plans"]["three"], every=2.0)


FIGURES = {
    "u_road": figure_u_road,
    "turn": figure_turn,
    "tight_passage": figure_tight,
    "sqp_convergence": figure_sqp,
}
