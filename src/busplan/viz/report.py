"""The swept-path report: one self-contained HTML page of a plan over its scenario (docs/report.md).

Built with Bokeh, its JavaScript inlined, so the page needs no server and no network. It shows:

- **the map**: the labelled regions, the reference (dashed), the planned path, the **body
  envelope** (the union of the body at every 5 cm of the path, as the judge samples it) and the
  **tyre envelope** (the wheelbase rectangle likewise), the body outside drivable space
  highlighted, the SQP iterates, each a layer the checkboxes (or the legend) switch; the bus at
  one station, moved by a slider or played; a scale bar; pan, wheel zoom, box zoom, and the
  toolbar's save (PNG of the current view);
- **along s**: the clearance from obstacle space, the lateral offset e_y, the heading error e_ψ,
  the curvature against ±κ_max and the body's exit from drivable space, at every station of the
  plan, with their values on hover;
- **a header**: the scenario, the status and message, the judge's figures, and the command that
  made the plan; a button that downloads the envelopes and the path as GeoJSON.

Per station: clearance = dist(body, obstacle space) (0 when touching or inside it); exit = the
largest distance of a body corner from drivable space (0 inside). The GeoJSON's coordinates are
the scenario's own metric frame [m], not longitude and latitude.
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np
import shapely
from numpy.typing import NDArray

from busplan.core.errors import BusplanError
from busplan.core.vehicle import ArticulatedBus
from busplan.io.envelopes import envelopes, outlines
from busplan.io.plan_file import PlanFile, as_plan
from busplan.world.labels import Label
from busplan.world.scenario import Scenario
from busplan.world.space import labelled_space

FloatArray = NDArray[np.float64]

#: Fill colours of the labels (as the PNG figures).
LABEL_COLOURS = {Label.DRIVABLE: "#9bd69b", Label.SWEEPABLE: "#f2dc6b", Label.OBSTACLE: "#e06666"}


def _rings(geom: Any) -> tuple[list[list[list[float]]], list[list[list[float]]]]:
    """A (multi)polygon as Bokeh multi_polygons data of one item: xs[polygon][ring], ys likewise."""
    xs: list[list[list[float]]] = []
    ys: list[list[list[float]]] = []
    for part in shapely.get_parts(geom):
        if part.geom_type != "Polygon" or part.is_empty:
            continue
        rings = [part.exterior, *part.interiors]
        xs.append([np.round(np.asarray(r.coords)[:, 0], 3).tolist() for r in rings])
        ys.append([np.round(np.asarray(r.coords)[:, 1], 3).tolist() for r in rings])
    return xs, ys


def _boundary_distance(area: Any, geoms: NDArray[np.object_]) -> FloatArray:
    """Each geometry's distance [m] to the boundary of ``area`` (a (multi)polygon), exact: the
    nearest of the boundary's segments by a GEOS tree, as ``g.distance(area.boundary)`` would give
    it one pair at a time; NaN for an empty boundary (as GEOS's distance to an empty geometry)."""
    coords = [shapely.get_coordinates(r) for r in shapely.get_rings(shapely.get_parts(area))]
    pieces = [np.stack([c[:-1], c[1:]], axis=1) for c in coords if len(c) > 1]
    if not pieces or len(geoms) == 0:
        return np.full(len(geoms), np.nan)
    segments = np.concatenate(pieces)
    tree = shapely.STRtree(shapely.linestrings(segments))
    (which, _), dist = tree.query_nearest(geoms, return_distance=True, all_matches=False)
    out = np.full(len(geoms), np.inf)
    out[which] = dist
    return out


def _geojson(geom: Any) -> dict[str, Any]:
    return json.loads(shapely.to_geojson(shapely.set_precision(geom, 1e-3)))


class ReportData:
    """What the page shows, computed from a scenario and a plan file's content (``plan``, format
    busplan-plan/1, checked by :func:`busplan.io.plan_file.check_plan` unless it is a
    :class:`~busplan.io.plan_file.PlanFile` already): the poses, the envelopes, the per-station
    figures and the footprints."""

    def __init__(self, scenario: Scenario, plan: PlanFile | dict[str, Any]) -> None:
        checked = as_plan(plan)
        p = checked.path
        self.scenario, self.plan = scenario, checked
        self.s = p.s
        self.x, self.y, self.h = p.x, p.y, p.heading
        self.phi = p.articulation_angle if p.articulation_angle is not None else np.zeros(len(self.x))
        self.curvature = p.curvature
        self.e_y = p.lateral_offset
        self.e_psi = p.heading_error
        space = labelled_space(scenario.regions)
        self.drivable = space.drivable
        self.allowed = space.allowed
        n = len(self.x)
        self.footprints = [
            [o for o in outlines(scenario, self.x[k], self.y[k], self.h[k], self.phi[k], False)]
            for k in range(n)
        ]
        bodies = np.array([shapely.Polygon(o) for fp in self.footprints for o in fp], dtype=object)
        per = len(self.footprints[0]) if n else 1
        shapely.prepare(self.allowed)
        inside = shapely.covers(self.allowed, bodies)
        gap = np.where(inside, _boundary_distance(self.allowed, bodies), 0.0)
        self.clearance = gap.reshape(n, per).min(axis=1) if n else np.zeros(0)
        corners = np.concatenate([o for fp in self.footprints for o in fp]) if n else np.zeros((0, 2))
        counts = [sum(len(o) for o in fp) for fp in self.footprints]
        points = shapely.points(corners)
        shapely.prepare(self.drivable)
        off = np.where(shapely.covers(self.drivable, points), 0.0, _boundary_distance(self.drivable, points))
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.intp)
        self.exit = np.maximum.reduceat(off, starts) if n else np.zeros(0)
        env = envelopes(scenario, self.x, self.y, self.h, self.phi)
        self.body_envelope, self.tyre_envelope = env.body, env.tyre
        self.outside = self.body_envelope.difference(self.drivable)

    def geojson(self) -> dict[str, Any]:
        """The envelopes, the part outside drivable space and the path as a GeoJSON FeatureCollection
        (coordinates in the scenario's metric frame [m])."""
        features = []
        for name, geom in (
            ("body envelope", self.body_envelope),
            ("tyre envelope", self.tyre_envelope),
            ("body outside drivable", self.outside),
            (
                "path",
                shapely.LineString(np.column_stack([self.x, self.y])) if len(self.x) > 1 else shapely.Point(),
            ),
        ):
            features.append({"type": "Feature", "properties": {"name": name}, "geometry": _geojson(geom)})
        return {
            "type": "FeatureCollection",
            "name": f"{self.scenario.name}: swept path",
            "crs_note": "the scenario's own metric frame [m], not longitude/latitude",
            "features": features,
        }


def report_html(scenario: Scenario, plan: PlanFile | dict[str, Any], *, command: str | None = None) -> str:
    """The report page of ``plan`` (a plan file's content, checked as :class:`ReportData` says) over
    ``scenario`` (module docstring). Raises :class:`BusplanError` when Bokeh is not installed, and
    :class:`~busplan.core.errors.InputFileError` naming the field when ``plan`` is malformed."""
    checked = as_plan(plan)
    try:
        import bokeh  # noqa: F401
    except ImportError:
        raise BusplanError("the report needs Bokeh; install it with: pip install 'busplan[report]'") from None
    from bokeh.embed import file_html
    from bokeh.resources import INLINE

    return file_html(_layout(scenario, checked, command), INLINE, title=f"busplan report: {scenario.name}")


def _layout(scenario: Scenario, plan: PlanFile, command: str | None) -> Any:
    from bokeh.layouts import column, row
    from bokeh.models import ColumnDataSource, CustomJS, HoverTool
    from bokeh.models.annotations import ScaleBar, Span
    from bokeh.models.annotations.dimensional import MetricLength
    from bokeh.models.widgets import Button, CheckboxGroup, Div, Slider
    from bokeh.plotting import figure

    data = ReportData(scenario, plan) if len(plan.path) else None
    header = Div(text=_header(scenario, plan, command), name="header", sizing_mode="stretch_width")
    fig = figure(
        match_aspect=True,
        sizing_mode="stretch_width",
        height=640,
        tools="pan,wheel_zoom,box_zoom,reset,save",
        active_scroll="wheel_zoom",
        x_axis_label="x [m]",
        y_axis_label="y [m]",
        name="map",
        background_fill_color="#f6e3e3",  # unlabelled space is obstacle (as the PNG figures draw it)
    )
    fig.add_layout(ScaleBar(range=fig.x_range, unit="m", dimensional=MetricLength(), location="bottom_left"))
    for label in (Label.DRIVABLE, Label.SWEEPABLE, Label.OBSTACLE):
        polys = [r.polygon for r in scenario.regions if r.label is label]
        if polys:
            xs, ys = _rings(shapely.union_all(polys))
            fig.multi_polygons(
                [xs],
                [ys],
                fill_color=LABEL_COLOURS[label],
                fill_alpha=0.7,
                line_alpha=0.0,
                legend_label=label.value,
                name=f"regions {label.value}",
            )
    ref = scenario.reference.position(np.linspace(0.0, scenario.reference.length, 400))
    fig.line(ref[:, 0], ref[:, 1], line_dash="dashed", color="black", legend_label="reference")
    layers: dict[str, Any] = {}
    if data is not None:
        for name, geom, style in (
            (
                "body envelope",
                data.body_envelope,
                {"fill_color": "#3b6fb6", "fill_alpha": 0.18, "line_color": "#1f3f73"},
            ),
            (
                "tyre envelope",
                data.tyre_envelope,
                {
                    "fill_color": None,
                    "line_color": "#1f3f73",
                    "hatch_pattern": "/",
                    "hatch_alpha": 0.35,
                    "hatch_color": "#1f3f73",
                },
            ),
            (
                "body outside drivable",
                data.outside,
                {"fill_color": "#c79a00", "fill_alpha": 0.85, "line_alpha": 0.0},
            ),
        ):
            xs, ys = _rings(geom)
            layers[name] = fig.multi_polygons([xs], [ys], legend_label=name, name=name, **style)
        path = ColumnDataSource(
            {
                "x": data.x,
                "y": data.y,
                "s": data.s,
                "e_y": data.e_y,
                "curvature": data.curvature,
                "clearance": data.clearance,
                "exit": data.exit,
            }
        )
        layers["path"] = fig.line(
            "x", "y", source=path, color="#1f3f73", line_width=2, legend_label="path", name="path"
        )
        dots = fig.scatter(
            "x", "y", source=path, size=4, color="#1f3f73", alpha=0.0, hover_alpha=1.0, name="path points"
        )
        fig.add_tools(
            HoverTool(
                renderers=[dots],
                tooltips=[
                    ("s", "@s{0.00} m"),
                    ("x, y", "@x{0.00}, @y{0.00} m"),
                    ("e_y", "@e_y{0.000} m"),
                    ("curvature", "@curvature{0.0000} 1/m"),
                    ("clearance", "@clearance{0.000} m"),
                    ("body exit", "@exit{0.000} m"),
                ],
            )
        )
        for k, it in enumerate(plan.iterates):
            layers[f"SQP iterate {k + 1}"] = fig.line(
                it.x,
                it.y,
                color="#7f7f7f",
                line_width=1,
                alpha=0.7,
                visible=False,
                legend_label="SQP iterates",
                name=f"SQP iterate {k + 1}",
            )
        fp = ColumnDataSource(
            {
                "xs": [[o[:, 0].tolist() for o in f] for f in data.footprints],
                "ys": [[o[:, 1].tolist() for o in f] for f in data.footprints],
            },
            name="footprints",
        )
        bus = ColumnDataSource({"xs": fp.data["xs"][0], "ys": fp.data["ys"][0]}, name="bus")
        fig.patches(
            "xs",
            "ys",
            source=bus,
            fill_color="#3b6fb6",
            fill_alpha=0.55,
            line_color="#0b2447",
            line_width=1.5,
            legend_label="bus at the station",
            name="bus footprint",
        )
    fig.legend.click_policy = "hide"
    fig.legend.location = "top_left"
    children: list[Any] = [header]
    if data is None:
        children.append(fig)
        return column(children, sizing_mode="stretch_width")
    along = _along(data)
    marker = Span(
        location=float(data.s[0]), dimension="height", line_color="#0b2447", line_width=2, name="marker"
    )
    along.add_layout(marker)
    slider = Slider(
        start=0,
        end=max(len(data.s) - 1, 1),
        value=0,
        step=1,
        title="station",
        name="slider",
        sizing_mode="stretch_width",
    )
    readout = Div(text=_readout(data, 0), name="readout")
    table = ColumnDataSource(
        {
            "s": data.s,
            "e_y": data.e_y,
            "curvature": data.curvature,
            "clearance": data.clearance,
            "exit": data.exit,
        },
        name="stations",
    )
    slider.js_on_change(
        "value",
        CustomJS(args={"fp": fp, "bus": bus, "marker": marker, "readout": readout, "t": table}, code=_SLIDE),
    )
    play = Button(label="▶ play", name="play", width=90)
    play.js_on_event("button_click", CustomJS(args={"slider": slider, "button": play}, code=_PLAY))
    names = list(layers)
    toggles = CheckboxGroup(
        labels=names, active=[k for k, n in enumerate(names) if layers[n].visible], name="layers"
    )
    toggles.js_on_change("active", CustomJS(args={"layers": [layers[n] for n in names]}, code=_TOGGLE))
    geo = Button(label="⇩ envelopes as GeoJSON", name="geojson", width=190)
    geo.js_on_event(
        "button_click",
        CustomJS(
            args={"text": json.dumps(data.geojson()), "name": f"{scenario.name}-envelopes.geojson"},
            code=_DOWNLOAD,
        ),
    )
    controls = row(play, slider, geo, sizing_mode="stretch_width")
    children += [
        controls,
        readout,
        row(column(fig, sizing_mode="stretch_width"), toggles, sizing_mode="stretch_width"),
        along,
    ]
    return column(children, sizing_mode="stretch_width")


def _along(data: ReportData) -> Any:
    from bokeh.models import HoverTool
    from bokeh.plotting import figure

    fig = figure(
        sizing_mode="stretch_width",
        height=300,
        x_axis_label="s [m]",
        y_axis_label="[m], [rad], [1/m]",
        tools="xpan,xwheel_zoom,reset,save",
        active_scroll="xwheel_zoom",
        name="along",
    )
    kmax = float(data.scenario.bus.max_curvature)
    series = (
        ("clearance [m]", data.clearance, "#2e8b3e"),
        ("lateral offset e_y [m]", data.e_y, "#1f3f73"),
        ("heading error e_ψ [rad]", data.e_psi, "#8e44ad"),
        ("curvature [1/m]", data.curvature, "#d35400"),
        ("body exit [m]", data.exit, "#c79a00"),
    )
    renderers: list[Any] = []
    for name, values, colour in series:
        renderers.append(fig.line(data.s, values, color=colour, line_width=2, legend_label=name, name=name))
    for sign in (1.0, -1.0):
        fig.line(
            [data.s[0], data.s[-1]],
            [sign * kmax] * 2,
            color="#d35400",
            line_dash="dashed",
            legend_label="curvature limit ±κ_max",
        )
    fig.add_tools(
        HoverTool(
            renderers=renderers[:1],
            mode="vline",
            tooltips=[("s", "@x{0.00} m"), ("clearance", "@y{0.000} m")],
        )
    )
    for r, (name, _, _) in zip(renderers[1:], series[1:], strict=True):
        fig.add_tools(
            HoverTool(renderers=[r], mode="vline", tooltips=[("s", "@x{0.00} m"), (name, "@y{0.0000}")])
        )
    fig.legend.click_policy = "hide"
    fig.legend.location = "top_right"
    return fig


def _fmt(v: Any, unit: str, digits: int = 3) -> str:
    return "–" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:.{digits}f} {unit}"


def _header(scenario: Scenario, plan: PlanFile, command: str | None) -> str:
    from html import escape

    v = plan.verdict
    bus = scenario.bus
    kind = "articulated" if isinstance(bus, ArticulatedBus) else "rigid"

    def figure(name: str) -> float | None:
        return None if v is None else getattr(v, name)

    figures = (
        f"clearance {_fmt(figure('min_clearance'), 'm')} · "
        f"max body exit {_fmt(figure('max_overhang_exit'), 'm')} · "
        f"swept outside drivable {_fmt(figure('swept_area_outside_drivable'), 'm²', 2)} · "
        f"penetration {_fmt(figure('penetration'), 'm')} · wheel exit {_fmt(figure('wheel_exit'), 'm')}"
    )
    made = plan.command or command
    return (
        f"<h2 style='margin:4px 0'>{escape(scenario.name)}: "
        f"<span id='status'>{escape(plan.status.value)}</span></h2>"
        f"<div>{escape(plan.message)}</div>"
        f"<div>vehicle {escape(bus.name)} ({kind}, {bus.length:.2f} m × {bus.width:.2f} m) · "
        f"judge: {figures}</div>"
        "<div style='color:#555'>regions: drivable green, sweepable yellow, obstacle red; unlabelled space "
        "(pale) is obstacle too</div>"
        f"<div style='color:#555'>made by: <code>{escape(made) if made else 'not recorded in the plan file'}"
        "</code></div>"
    )


def _readout(data: ReportData, k: int) -> str:
    return (
        f"s = {data.s[k]:.2f} m · e_y = {data.e_y[k]:.3f} m · curvature = {data.curvature[k]:.4f} 1/m · "
        f"clearance = {data.clearance[k]:.3f} m · body exit = {data.exit[k]:.3f} m"
    )


_SLIDE = """
const k = cb_obj.value;
bus.data = {xs: fp.data.xs[k], ys: fp.data.ys[k]};
marker.location = t.data.s[k];
const f = (v, d) => Number(v).toFixed(d);
readout.text = `s = ${f(t.data.s[k], 2)} m · e_y = ${f(t.data.e_y[k], 3)} m · `
  + `curvature = ${f(t.data.curvature[k], 4)} 1/m · `
  + `clearance = ${f(t.data.clearance[k], 3)} m · body exit = ${f(t.data.exit[k], 3)} m`;
"""

_PLAY = """
if (window._busplan_timer) {
  clearInterval(window._busplan_timer); window._busplan_timer = null; button.label = "▶ play";
} else {
  button.label = "❚❚ pause";
  window._busplan_timer = setInterval(() => {
    slider.value = slider.value >= slider.end ? slider.start : slider.value + 1;
  }, 60);
}
"""

_TOGGLE = """
layers.forEach((r, i) => { r.visible = cb_obj.active.includes(i); });
"""

_DOWNLOAD = """
const blob = new Blob([text], {type: "application/geo+json"});
const a = document.createElement("a");
a.href = URL.createObjectURL(blob); a.download = name;
document.body.appendChild(a); a.click(); a.remove();
"""


def write_report(
    path: Any, scenario: Scenario, plan: PlanFile | dict[str, Any], *, command: str | None = None
) -> None:
    """Write the report page of ``plan`` (a :class:`~busplan.io.plan_file.PlanFile`, or a plan
    file's content, checked first) over ``scenario`` to ``path`` (atomically). Raises
    :class:`BusplanError` when Bokeh is not installed or ``plan`` is malformed."""
    from busplan.io.files import atomic_write

    text = report_html(scenario, plan, command=command).encode("utf-8")
    atomic_write(path, lambda f: f.write(text))
