"""The typer application; subcommand modules are imported here so they register."""

from __future__ import annotations

import importlib
import os
from collections.abc import Callable
from typing import Any

import typer
from typer.core import TyperCommand, TyperGroup


def _plain_flags(params: list[Any]) -> list[Any]:
    """Blank the metavar of boolean flags: typer's rich help prints ``<bool>`` as if a flag took a value."""
    for p in params:
        if getattr(p, "is_flag", False) and p.metavar is None:
            p.metavar = ""
    return params


class _Command(TyperCommand):
    """A subcommand whose help lists flags (``--quick``, ``--force``) without a value type."""

    def get_params(self, ctx: Any) -> list[Any]:
        return _plain_flags(super().get_params(ctx))


class _Group(TyperGroup):
    """The ``bayeskino`` group, with the same flag display as its subcommands."""

    def get_params(self, ctx: Any) -> list[Any]:
        return _plain_flags(super().get_params(ctx))


class _App(typer.Typer):
    """``typer.Typer`` whose commands default to :class:`_Command`."""

    def command(self, name: str | None = None, *, cls: type[TyperCommand] | None = None, **kwargs: Any) -> Callable:
        return super().command(name, cls=cls or _Command, **kwargs)


app = _App(
    cls=_Group,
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
