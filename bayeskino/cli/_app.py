"""The typer application; subcommand modules are imported here so they register."""

from __future__ import annotations

import importlib
import os

import typer

app = typer.Typer(
    name="bayeskino",
    help="Bayesian learning from demonstration with kinodynamic motion planning.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


@app.callback()
def _root() -> None:
    """Bayesian learning from demonstration with kinodynamic motion planning."""


@app.command()
def version() -> None:
    """Print the bayeskino version."""
    from bayeskino import __version__

    typer.echo(__version__)


#: Subcommand modules of this package; each defines commands on ``app``.
_COMMAND_MODULES = ("demos", "fit", "train", "plan", "export", "run")


def _register() -> None:
    for name in _COMMAND_MODULES:
        try:
            importlib.import_module(f"bayeskino.cli.{name}")
        except ModuleNotFoundError as exc:  # a stage not written yet (or its extra not installed)
            if exc.name != f"bayeskino.cli.{name}":
                raise


def main() -> None:
    """Entry point of the ``bayeskino`` console script."""
    os.environ.setdefault("JAX_PLATFORMS", "cpu")
    os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")
    _register()
    app()
