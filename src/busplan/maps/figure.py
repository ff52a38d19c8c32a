"""Figures of imported routes: the plan (:func:`busplan.viz.plan_figure.figure_plan`) over the map.

The map background shows the window's vehicle lanelets (grey outlines) and its lines coloured by
what they mean for the bus: low curbs in the sweepable colour, high curbs, road borders, walls,
fences and guard rails in the obstacle colour, markings and virtual lines thin grey.
"""

from __future__ import annotations

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from busplan.maps.labelling import LineEffect, MapWindow, line_effect, polygons_of
from busplan.maps.settings import ImportSettings
from busplan.planning.plan import Plan
from busplan.viz.plan_figure import figure_plan
from busplan.world.scenario import Scenario

#: Line colours by effect: darker than the region fills, so that the curbs stand out.
LINE_COLOURS = {
    LineEffect.SWEEPABLE_BEYOND: "#b58900",
    LineEffect.OBSTACLE_BEYOND: "#a4161a",
    LineEffect.NONE: "0.55",
}


def draw_map(ax: Axes, window: MapWindow, settings: ImportSettings) -> None:
    """Lanelet outlines and lines of the map window, coloured by their effect (see module docstring)."""
    for geom in window.road:
        for poly in polygons_of(geom):
            xy = np.asarray(poly.exterior.coords)
            ax.plot(xy[:, 0], xy[:, 1], color="0.45", linewidth=0.4, zorder=2)
    for line in window.lines:
        effect = line_effect(
            line.kind,
            line.subtype,
            curb_without_subtype=settings.curb_without_subtype,
            low_as_high=settings.low_curbs_as_high,
        )
        width = 0.5 if effect is LineEffect.NONE else 1.6
        ax.plot(line.xy[:, 0], line.xy[:, 1], color=LINE_COLOURS[effect], linewidth=width, zorder=3)


def figure_route(
    scenario: Scenario,
    plan: Plan,
    window: MapWindow,
    settings: ImportSettings,
    *,
    sweepable_is_obstacle: bool = False,
) -> Figure:
    """:func:`~busplan.viz.plan_figure.figure_plan` with the map window drawn under the footprints."""
    fig = figure_plan(scenario, plan, sweepable_is_obstacle=sweepable_is_obstacle)
    ax = fig.axes[0]
    draw_map(ax, window, settings)
    legend = ax.get_legend()
    handles = list(legend.legend_handles) if legend is not None else []
    handles += [
        Line2D([], [], color=LINE_COLOURS[LineEffect.SWEEPABLE_BEYOND], linewidth=1.6, label="low curb"),
        Line2D(
            [],
            [],
            color=LINE_COLOURS[LineEffect.OBSTACLE_BEYOND],
            linewidth=1.6,
            label="high curb, border, wall",
        ),
        Line2D([], [], color=LINE_COLOURS[LineEffect.NONE], linewidth=0.5, label="marking, virtual line"),
        Line2D([], [], color="0.45", linewidth=0.4, label="lanelet outline"),
    ]
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    return fig
