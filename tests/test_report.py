"""The swept-path report: its content against the plan (Python), and the page in a real headless
Chromium driven by Playwright (no console errors, the slider moves the bus, a layer toggles, hover
shows a value, the screenshot is not blank)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("bokeh")

import shapely

import busplan
from busplan.viz.report import ReportData, report_html
from busplan.world.scenario import body_outlines

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
#: CI installs Chromium and sets this: there a missing browser is a failure, not a skip.
REQUIRE_BROWSER = os.environ.get("BUSPLAN_REQUIRE_BROWSER") == "1"


@pytest.fixture(scope="module")
def made(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, dict[str, Any]]:
    """The tight-passage example planned by the command, with its plan file and report."""
    out = tmp_path_factory.mktemp("report")
    plan, report = out / "plan.json", out / "report.html"
    r = subprocess.run(
        [sys.executable, "-m", "busplan.cli", "plan", str(EXAMPLES / "tight_passage.toml"), "-o", str(plan),
         "--report", str(report)],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert r.returncode == 0, r.stdout + r.stderr
    return plan, report, json.loads(plan.read_text(encoding="utf-8"))


def test_the_report_is_one_offline_file_with_the_plans_geometry(
    made: tuple[Path, Path, dict[str, Any]],
) -> None:
    _, report, plan = made
    html = report.read_text(encoding="utf-8")
    assert report.stat().st_size < 5_000_000
    assert "<script src=" not in html and "<link" not in html and "cdn.bokeh.org" not in html
    assert plan["command"].startswith("busplan plan") and plan["command"].split()[-1] == str(report)
    assert plan["iterates"] and len(plan["iterates"][0]["x"]) > 10
    sc = busplan.load_scenario(EXAMPLES / "tight_passage.toml")
    data = ReportData(sc, plan)
    for k in range(0, len(data.x), 7):
        body = shapely.Polygon(body_outlines(sc.bus, data.x[k], data.y[k], data.h[k])[0][1])
        assert data.body_envelope.buffer(1e-6).covers(body)
    assert data.body_envelope.buffer(1e-6).covers(data.tyre_envelope)
    assert float(np.min(data.clearance)) >= plan["verdict"]["min_clearance"] - 1e-3
    names = [f["properties"]["name"] for f in data.geojson()["features"]]
    assert names == ["body envelope", "tyre envelope", "body outside drivable", "path"]
    again = report_html(sc, plan)
    assert "SQP iterate 1" in again and "footprints" in again


def test_clearance_and_exit_per_pose_are_geos_distances_one_pair_at_a_time(
    made: tuple[Path, Path, dict[str, Any]],
) -> None:
    """The per-pose figures come from a tree of boundary segments: the same as GEOS's distance of
    each body to the allowed space's boundary (0 where it is not covered) and of each outline
    corner to drivable space, computed pose by pose."""
    _, _, plan = made
    sc = busplan.load_scenario(EXAMPLES / "tight_passage.toml")
    data = ReportData(sc, plan)
    boundary = data.allowed.boundary
    for k in range(len(data.x)):
        bodies = [shapely.Polygon(o) for o in data.footprints[k]]
        clear = min(float(b.distance(boundary)) if data.allowed.covers(b) else 0.0 for b in bodies)
        exit_ = max(float(data.drivable.distance(shapely.Point(c))) for o in data.footprints[k] for c in o)
        assert data.clearance[k] == pytest.approx(clear, abs=1e-12)
        assert data.exit[k] == pytest.approx(exit_, abs=1e-12)
    assert np.any(data.exit > 0.01)  # the overhang leaves drivable space somewhere: the test bites


def test_rigid_envelopes_place_the_outline_as_pose_by_pose() -> None:  # io.envelopes uses outline_at
    from busplan.judge.geometry import outline_at
    from busplan.world.scenario import place

    bus = busplan.load_scenario(EXAMPLES / "tight_passage.toml").bus
    rng = np.random.default_rng(3)
    x, y, h = rng.uniform(-50, 50, 20), rng.uniform(-50, 50, 20), rng.uniform(-4, 4, 20)
    got = outline_at(np.asarray(bus.outline(), dtype=float), x, y, h)
    for k in range(20):
        assert np.allclose(got[k], place(bus.outline(), x[k], y[k], h[k]), atol=1e-12, rtol=0)


def test_report_command_and_its_bad_input(made: tuple[Path, Path, dict[str, Any]], tmp_path: Path) -> None:
    plan_file, _, _ = made
    cmd = [
        sys.executable,
        "-m",
        "busplan.cli",
        "report",
        str(EXAMPLES / "tight_passage.toml"),
        str(plan_file),
    ]
    ok = subprocess.run([*cmd, "-o", str(tmp_path / "r.html")], capture_output=True, text=True, timeout=600)
    assert ok.returncode == 0 and (tmp_path / "r.html").stat().st_size > 100_000, ok.stderr
    for args, words in (
        (["-o", str(tmp_path / "r.png")], "a report is an .html file"),
        (["-o", str(plan_file)], "refusing to overwrite it"),
    ):
        bad = subprocess.run([*cmd, *args], capture_output=True, text=True, timeout=300)
        assert bad.returncode == 2 and words in bad.stderr and "Traceback" not in bad.stderr
    broken = tmp_path / "broken.json"
    broken.write_text('{"format": "busplan-plan/1", "path": {"x": [1, 2], "y": [0], "heading": [0, 0]}}')
    bad = subprocess.run(
        [sys.executable, "-m", "busplan.cli", "report", str(EXAMPLES / "tight_passage.toml"), str(broken),
         "-o", str(tmp_path / "b.html")],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert bad.returncode == 2 and "different lengths" in bad.stderr and not (tmp_path / "b.html").exists()


@pytest.fixture(scope="module")
def page(made: tuple[Path, Path, dict[str, Any]]) -> Iterator[Any]:
    """The report open in headless Chromium; ``page.console_errors`` collects the console's errors."""
    if CHROMIUM is None:
        if REQUIRE_BROWSER:
            pytest.fail("BUSPLAN_REQUIRE_BROWSER=1 but no chromium on PATH")
        pytest.skip("no chromium on PATH (Debian: apt-get install chromium)")
    sync_api = pytest.importorskip("playwright.sync_api")
    _, report, _ = made
    with sync_api.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        pg = browser.new_page(viewport={"width": 1400, "height": 1300})
        errors: list[str] = []
        pg.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
        pg.on("pageerror", lambda e: errors.append(str(e)))
        pg.goto(report.as_uri())
        pg.wait_for_function(
            "() => window.Bokeh && Bokeh.documents.length && Object.keys(Bokeh.index).length"
        )
        pg.wait_for_timeout(500)
        pg.console_errors = errors  # type: ignore[attr-defined]
        yield pg
        browser.close()


def _model(page: Any, name: str, expr: str) -> Any:
    return page.evaluate(
        f"() => {{ const m = Bokeh.documents[0].get_model_by_name({name!r}); return {expr}; }}"
    )


def test_the_page_loads_without_console_errors(page: Any) -> None:
    assert page.console_errors == []


def test_the_slider_moves_the_bus_to_the_next_pose(
    page: Any, made: tuple[Path, Path, dict[str, Any]]
) -> None:
    _, _, plan = made
    sc = busplan.load_scenario(EXAMPLES / "tight_passage.toml")
    p = plan["path"]
    for k in (0, 9, 10):
        page.evaluate(f"() => {{ Bokeh.documents[0].get_model_by_name('slider').value = {k}; }}")
        xs = np.asarray(_model(page, "bus", "m.data.xs[0]"), dtype=float)
        ys = np.asarray(_model(page, "bus", "m.data.ys[0]"), dtype=float)
        want = body_outlines(sc.bus, p["x"][k], p["y"][k], p["heading"][k])[0][1]
        assert np.allclose(np.column_stack([xs, ys]), want, atol=1e-6)
    assert "s = " in _model(page, "readout", "m.text")


def test_a_layer_checkbox_hides_its_layer(page: Any) -> None:
    assert _model(page, "body envelope", "m.visible") is True
    page.get_by_text("body envelope", exact=True).last.click()
    page.wait_for_timeout(200)
    assert _model(page, "body envelope", "m.visible") is False
    page.get_by_text("body envelope", exact=True).last.click()
    page.wait_for_timeout(200)
    assert _model(page, "body envelope", "m.visible") is True


def test_hover_shows_a_station_of_the_plan_file(page: Any, made: tuple[Path, Path, dict[str, Any]]) -> None:
    _, _, plan = made
    k = 40
    page.evaluate("() => { Bokeh.documents[0].get_model_by_name('slider').value = 0; }")
    x, y = plan["path"]["x"][k], plan["path"]["y"][k]
    at = page.evaluate(
        """([x, y]) => {
            const fig = Bokeh.documents[0].get_model_by_name('map');
            const view = Bokeh.index.get_one(fig);
            const r = view.canvas_view.el.getBoundingClientRect();
            return [r.left + view.frame.x_scale.compute(x), r.top + view.frame.y_scale.compute(y)];
        }""",
        [x, y],
    )
    page.mouse.move(at[0] + 0.5, at[1] + 0.5)
    page.wait_for_timeout(400)
    tip = page.locator("div.bk-tooltip-content").first.inner_text()
    assert f"{plan['path']['s'][k]:.2f} m" in tip


def test_a_screenshot_is_not_blank(page: Any, tmp_path: Path) -> None:
    from PIL import Image

    shot = tmp_path / "page.png"
    page.screenshot(path=str(shot), full_page=True)
    img = np.asarray(Image.open(shot).convert("RGB"), dtype=float)
    assert img.std() > 20.0 and len(np.unique(img.reshape(-1, 3), axis=0)) > 200


def test_a_refused_plan_reports_its_map_and_message() -> None:
    """A plan without a path (refused before its first QP) still gives a page: the map, the
    reference and the message, and no bus controls."""
    sc = busplan.load_scenario(EXAMPLES / "tight_passage.toml")
    plan = {
        "format": "busplan-plan/1", "scenario": sc.name, "status": "infeasible",
        "message": "no safe path found: the body does not fit at s = 40.0–45.0 m", "verdict": None,
        "path": {k: [] for k in ("s", "x", "y", "heading", "curvature", "lateral_offset", "heading_error")},
    }  # fmt: skip
    html = report_html(sc, plan)
    assert "the body does not fit at s = 40.0" in html  # (the en dash is JSON-escaped in the page)
    assert '"name":"map"' in html and '"name":"slider"' not in html
