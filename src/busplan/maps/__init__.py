"""Scenarios from HD maps (docs/maps.md).

:mod:`busplan.maps.lanelet2` reads Lanelet2 OSM maps (optional dependency ``lanelet2``, installed
with ``pip install 'busplan[maps]'``), routes a bus on them and builds scenario documents in the
format of docs/scenario-format.md. The modules, in the order data flows through them:

- :mod:`~busplan.maps.settings`: :class:`ImportSettings`, every choice of the import with its unit;
- :mod:`~busplan.maps.osm_check`: the OSM XML checked in one streaming pass before lanelet2 reads it;
- :mod:`~busplan.maps.lanelet2`: :class:`Lanelet2Map` (load, route, window, build the document);
- :mod:`~busplan.maps.routes`: candidate bus routes that turn through intersections;
- :mod:`~busplan.maps.labelling`: the tag → label table and the labelled regions (no lanelet2 here);
- :mod:`~busplan.maps.reference`: the reference path from the route's centrelines;
- :mod:`~busplan.maps.span`: where on that reference the bus can start and stop;
- :mod:`~busplan.maps.toml_writer`: the scenario document as TOML;
- :mod:`~busplan.maps.figure`: plans drawn over the map;
- OpenDRIVE: :mod:`~busplan.maps.xodr` (the map, read through the typed attribute readers of
  :mod:`~busplan.maps.xodr_attributes` and the plan view of :mod:`~busplan.maps.xodr_geometry`),
  :mod:`~busplan.maps.xodr_routes` (turning movements) and :mod:`~busplan.maps.xodr_import`.

Nothing here imports lanelet2 until a map is loaded, so the package imports without it.
"""

from busplan.maps.errors import MapError, MissingDependencyError
from busplan.maps.settings import DEFAULT_ORIGIN, ImportSettings

__all__ = ["DEFAULT_ORIGIN", "ImportSettings", "MapError", "MissingDependencyError"]
