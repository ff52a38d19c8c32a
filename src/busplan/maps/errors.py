"""Errors of the map importers, rooted in :class:`busplan.BusplanError` like every other user error."""

from __future__ import annotations

from busplan.core.errors import BusplanError

#: How to get the optional map dependencies.
INSTALL_HINT = "install it with: pip install 'busplan[maps]'  (or: pip install 'lanelet2>=1.2.3')"


class MapError(BusplanError, ValueError):
    """A map cannot be read, or a route or an id in it is invalid. The message names the map file,
    the lanelet ids and what was expected."""


class MissingDependencyError(BusplanError, ImportError):
    """An optional dependency (lanelet2) is not installed; the message says how to install it."""
