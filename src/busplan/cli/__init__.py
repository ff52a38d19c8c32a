"""The ``busplan`` command line: :mod:`busplan.cli.app` holds the app and the entry point
:func:`main`; one module per command; :mod:`busplan.cli.common` the helpers they share."""

from __future__ import annotations


def main() -> None:
    """The console entry point (``busplan``): :func:`busplan.cli.app.main`."""
    from busplan.cli.app import main as run_app

    run_app()
