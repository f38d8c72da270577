"""``python -m bayeskino.cli``: the same as the ``bayeskino`` command."""

from bayeskino.cli._app import main

main()
