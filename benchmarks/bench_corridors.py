"""Corridor build and query times on a 200 m curved street with three obstacles (spacing 0.1 m).

Run: .venv/bin/python benchmarks/bench_corridors.py
"""

from __future__ import annotations

import time

import numpy as np
import shapely

from busplan.core.geometry import ReferencePath
from busplan.planning.corridors import CorridorKind, Corridors, CorridorSettings
from busplan.planning.space import label_space
from busplan.world.scenario import Label, Region


def street() -> tuple[ReferencePath, list[Region]]:
    """A 200 m S-bend (y = 15 sin(x/25), |κ| ≤ 0.024 1/m), lane ±2 m, sweepable kerbs to ±3.5 m,
    a car parked on the right half in the lane, a bollard and a traffic island to be kept on the left."""
    x = np.linspace(0.0, 183.5, 93)
    path = ReferencePath.from_points(np.c_[x, 15.0 * np.sin(x / 25.0)])
    s = np.linspace(-10.0, path.length + 10.0, 2201)
    centre = shapely.LineString(path.position(s))
    lane = centre.buffer(2.0, cap_style="flat")
    kerb = centre.buffer(3.5, cap_style="flat")

    def box_at(s0: float, e0: float, length: float, width: float) -> shapely.Polygon:
        (cx, cy), psi = path.position(s0) + e0 * path.normal(s0), float(path.heading(s0))
        b = shapely.box(-length / 2, -width / 2, length / 2, width / 2)
        return shapely.affinity.translate(shapely.affinity.rotate(b, psi, use_radians=True), cx, cy)

    regions = [
        Region(Label.DRIVABLE, lane, "lane"),
        Region(Label.SWEEPABLE, kerb, "kerb"),
        Region(Label.OBSTACLE, box_at(60.0, -2.4, 4.6, 1.9), "parked car"),
        Region(
            Label.OBSTACLE,
            shapely.Point(path.position(110.0) + 1.2 * path.normal(110.0)).buffer(0.1),
            "bollard",
        ),
        Region(Label.OBSTACLE, box_at(150.0, 0.0, 6.0, 1.0), "island", side="left"),
    ]
    return path, regions


def main() -> None:
    path, regions = street()
    space = label_space(regions)
    settings = CorridorSettings(spacing=0.1, window=0.5)
    times = []
    for _ in range(22):  # the first run is a warm-up
        t0 = time.perf_counter()
        c = Corridors.build(space, path, regions, s_min=-3.0, s_max=path.length + 3.0, settings=settings)
        times.append(time.perf_counter() - t0)
    times = times[1:]
    print(f"road {path.length:.1f} m, {len(c.stations)} stations, 3 obstacles")
    print(f"build (BODY + WHEELS): best {min(times) * 1e3:.1f} ms, median {np.median(times) * 1e3:.1f} ms")

    s = np.random.default_rng(0).uniform(c.s_min, c.s_max, 100_000)
    for kind in CorridorKind:
        c.bounds(kind, s)  # warm-up
        q = []
        for _ in range(50):
            t0 = time.perf_counter()
            c.bounds(kind, s)
            q.append(time.perf_counter() - t0)
        print(f"100,000 queries ({kind}): best {min(q) * 1e3:.2f} ms, median {np.median(q) * 1e3:.2f} ms")
    lower, upper = c.bounds(CorridorKind.BODY, np.array([60.0, 110.0, 150.0]))
    print("BODY bounds at s = 60 (car), 110 (bollard), 150 (island):", np.c_[lower, upper].round(3).tolist())


if __name__ == "__main__":
    main()
