"""Write the small Lanelet2 test maps of tests/test_lanelet2.py (run from the repository root).

Each map is described in local metres (x east, y north) around the Karlsruhe origin (49.0, 8.4); the
nodes get the latitude and longitude that lanelet2's UtmProjector maps back onto exactly those
metres (to ~1e-8 m), so the tests can probe known coordinates.

curbs.osm: one straight lane along +x, y ∈ [−1.75, 1.75], in three lanelets A (x 0–20), B (20–40),
C (40–60):
    right bounds: A curbstone/low, B curbstone/high, C curbstone/low;
    left bounds:  A curbstone (no subtype), B road_border, C curbstone/high;
    walkway area x 0–40, y −5 … −1.75 (beyond A's low curb and B's high curb);
    vegetation area x 50–60, y −4 … −1.75 (beyond C's low curb);
    a fence across the walkway at x = 10, y −4.5 … −2.5.

lanes.osm: two lanes side by side along +x and an oncoming lane beyond a narrow island:
    lanelet 200 (x 0–40, y −1.75 … 1.75), 201 beside it (y 1.75 … 5.25, same direction, dashed
    line between), 203 after 200 (x 40–60), 204 before 200 (x −20–0);
    200's right bound curbstone/low at y = −1.75; traffic island y −3.25 … −1.75 (x 0–40);
    lanelet 202, oncoming (drawn towards −x), y −6.75 … −3.25, left bound curbstone/low;
    201's left bound a wall at y = 5.25.
"""

from __future__ import annotations

import sys
from pathlib import Path
from xml.sax.saxutils import quoteattr

from lanelet2.core import BasicPoint3d
from lanelet2.io import Origin
from lanelet2.projection import UtmProjector

HERE = Path(__file__).resolve().parent
ORIGIN = (49.0, 8.4)


class OsmWriter:
    def __init__(self) -> None:
        self.projector = UtmProjector(Origin(*ORIGIN))
        self.nodes: dict[tuple[float, float], int] = {}
        self.node_lines: list[str] = []
        self.ways: list[str] = []
        self.relations: list[str] = []
        self.next_node = 1000

    def node(self, x: float, y: float) -> int:
        key = (round(x, 6), round(y, 6))
        if key not in self.nodes:
            gps = self.projector.reverse(BasicPoint3d(x, y, 0.0))
            nid = self.next_node
            self.next_node += 1
            self.nodes[key] = nid
            self.node_lines.append(
                f"  <node id='{nid}' visible='true' version='1' lat='{gps.lat:.11f}' lon='{gps.lon:.11f}' />"
            )
        return self.nodes[key]

    def way(self, wid: int, points: list[tuple[float, float]], **tags: str) -> int:
        refs = "".join(f"    <nd ref='{self.node(x, y)}' />\n" for x, y in points)
        tag = "".join(f"    <tag k={quoteattr(k)} v={quoteattr(v)} />\n" for k, v in tags.items())
        self.ways.append(f"  <way id='{wid}' visible='true' version='1'>\n{refs}{tag}  </way>")
        return wid

    def relation(self, rid: int, members: list[tuple[str, int]], **tags: str) -> None:
        mem = "".join(f"    <member type='way' ref='{ref}' role='{role}' />\n" for role, ref in members)
        tag = "".join(f"    <tag k={quoteattr(k)} v={quoteattr(v)} />\n" for k, v in tags.items())
        self.relations.append(f"  <relation id='{rid}' visible='true' version='1'>\n{mem}{tag}  </relation>")

    def lanelet(self, rid: int, left: int, right: int, one_way: str = "yes") -> None:
        self.relation(
            rid, [("left", left), ("right", right)], type="lanelet", subtype="road", location="urban",
            one_way=one_way, region="de",
        )  # fmt: skip

    def area(self, rid: int, outer: int, subtype: str) -> None:
        self.relation(rid, [("outer", outer)], type="multipolygon", subtype=subtype, location="urban")

    def text(self) -> str:
        body = "\n".join(self.node_lines + self.ways + self.relations)
        head = "<?xml version='1.0' encoding='UTF-8'?>\n<osm version='0.6' generator='make_test_maps.py'>"
        return f"{head}\n{body}\n</osm>\n"


def box(x0: float, y0: float, x1: float, y1: float) -> list[tuple[float, float]]:
    return [(x0, y0), (x1, y0), (x1, y1), (x0, y1), (x0, y0)]


def curbs() -> str:
    w = OsmWriter()
    ya, yb = -1.75, 1.75
    for k, (x0, x1) in enumerate(((0.0, 20.0), (20.0, 40.0), (40.0, 60.0))):
        right_tags = [{"type": "curbstone", "subtype": "low"}, {"type": "curbstone", "subtype": "high"}][
            k % 2
        ]
        left_tags = [
            {"type": "curbstone"},
            {"type": "road_border"},
            {"type": "curbstone", "subtype": "high"},
        ][k]
        left = w.way(10 + 2 * k, [(x0, yb), (x0 + 10.0, yb), (x1, yb)], **left_tags)
        right = w.way(11 + 2 * k, [(x0, ya), (x0 + 10.0, ya), (x1, ya)], **right_tags)
        w.lanelet(100 + k, left, right)
    w.area(120, w.way(20, box(0.0, -5.0, 40.0, ya)), "walkway")
    w.area(121, w.way(21, box(50.0, -4.0, 60.0, ya)), "vegetation")
    w.way(22, [(10.0, -4.5), (10.0, -2.5)], type="fence")
    return w.text()


def lanes() -> str:
    w = OsmWriter()
    y0, y1, y2 = -1.75, 1.75, 5.25
    w.way(30, [(-20.0, y0), (0.0, y0)], type="curbstone", subtype="low")
    w.way(31, [(-20.0, y1), (0.0, y1)], type="line_thin", subtype="solid")
    w.lanelet(204, 31, 30)
    w.way(32, [(0.0, y0), (20.0, y0), (40.0, y0)], type="curbstone", subtype="low")
    w.way(33, [(0.0, y1), (20.0, y1), (40.0, y1)], type="line_thin", subtype="dashed")
    w.way(34, [(0.0, y2), (20.0, y2), (40.0, y2)], type="wall")
    w.lanelet(200, 33, 32)
    w.lanelet(201, 34, 33)
    w.way(35, [(40.0, y0), (60.0, y0)], type="curbstone", subtype="low")
    w.way(36, [(40.0, y1), (60.0, y1)], type="line_thin", subtype="solid")
    w.lanelet(203, 36, 35)
    # the oncoming lane, drawn towards −x: its left bound is the island's far curb
    w.way(37, [(40.0, -3.25), (20.0, -3.25), (0.0, -3.25)], type="curbstone", subtype="low")
    w.way(38, [(40.0, -6.75), (20.0, -6.75), (0.0, -6.75)], type="road_border")
    w.lanelet(202, 37, 38)
    w.area(220, w.way(39, box(0.0, -3.25, 40.0, y0)), "traffic_island")
    return w.text()


MAPS = {"curbs.osm": curbs, "lanes.osm": lanes}


def main() -> None:
    for name, make in MAPS.items():
        path = HERE / name
        path.write_text(make(), encoding="utf-8")
        print(f"wrote {path}", file=sys.stderr)


if __name__ == "__main__":
    main()
