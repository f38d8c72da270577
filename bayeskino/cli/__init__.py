"""The ``bayeskino`` command line: ``bayeskino run`` and one subcommand per stage.

Each subcommand lives in its own module of this package and registers itself on :data:`app`.
"""

from __future__ import annotations

from bayeskino.cli._app import app as app
from bayeskino.cli._app import main as main

__all__ = ["app", "main"]
