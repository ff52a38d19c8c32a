"""``python -m busplan.cli``: the same as the ``busplan`` command."""

from busplan.cli.app import main

main()
