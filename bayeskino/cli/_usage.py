"""One convention for every subcommand's errors: exit codes, option names in messages, input files.

Exit codes: 0 success; 1 the work ran but did not succeed (``plan`` found no plan);
2 a usage error: bad input files or bad option values, reported as one ``error: ...`` line on
stderr (typer's own usage errors, such as a missing option, exit 2 as well).

The library's messages name the configuration fields (``PlannerConfig.max_iterations``);
:func:`in_option_names` rewrites them to the option the user typed (``--iterations``) here, in
the command-line layer, so the library's messages stay what they are for Python callers.
"""

from __future__ import annotations

import re
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import typer

from bayeskino.errors import ArtifactError, BayeskinoError, ValidationError

__all__ = ["FAILED", "USAGE_ERROR", "in_option_names", "load_demo_set", "usage_error"]

#: Exit code of a usage error: bad input files or option values.
USAGE_ERROR = 2
#: Exit code of work that ran but did not succeed (no plan found).
FAILED = 1

#: Suffixes of recordings that ``bayeskino demos`` converts (``--from``; BVH: ``--from-bvh``).
_RECORDING_SUFFIXES = (".csv", ".tsv", ".txt", ".bvh")


def in_option_names(message: str, options: Mapping[str, str]) -> str:
    """Rewrite configuration field names in an error message to the command-line options.

    A field is replaced where the message names it with its class (``PlannerConfig.max_iterations``)
    and, when the field name holds an underscore (so it cannot be an ordinary word), also bare
    (``angle_unit``); ``field=value`` becomes ``--option value``.

    Args:
        message: the library's error message.
        options: field name -> option, e.g. ``{"max_iterations": "--iterations"}``.

    Returns:
        The message with every matching field name replaced.
    """
    for field, option in options.items():
        prefix = r"\b[A-Z][A-Za-z0-9]*\."
        pattern = rf"(?:{prefix})?\b{re.escape(field)}\b" if "_" in field else rf"{prefix}{re.escape(field)}\b"
        message = re.sub(rf"{pattern}(=)?", lambda m, o=option: o + (" " if m.group(1) else ""), message)
    return message


def usage_error(exc: BayeskinoError, options: Mapping[str, str] | None = None) -> typer.Exit:
    """Print ``error: <message>`` (fields renamed to ``options``) on stderr; the Exit to raise.

    Args:
        exc: the library's exception.
        options: field name -> command-line option (see :func:`in_option_names`).

    Returns:
        ``typer.Exit(2)``; raise it ``from None`` (the message is the whole report).
    """
    typer.echo(f"error: {in_option_names(str(exc), options or {})}", err=True)
    return typer.Exit(code=USAGE_ERROR)


def load_demo_set(path: Path, *, command: str, option: str = "--demos") -> Any:
    """Load the :class:`~bayeskino.containers.DemoSet` artifact a subcommand's option names.

    Args:
        path: the file the user gave.
        command: the subcommand (``run``, ``fit``...), for the message.
        option: the option that named the file.

    Returns:
        The DemoSet.

    Raises:
        ValidationError: the file is a recording or another file that is not a saved DemoSet;
            the message says how to make one with ``bayeskino demos``.
        ArtifactError: a missing or damaged DemoSet artifact.
    """
    from bayeskino.containers.demos import DemoSet

    how = (
        f"{option} {path}: not a saved DemoSet; `bayeskino {command} {option}` takes the .npz artifact that "
        f"`bayeskino demos` writes. Make one from recordings with `bayeskino demos --from {path} --out demos.npz` "
        "(BVH motion capture: --from-bvh; add --slice-by-goals to cut pick/place/reset), then pass "
        f"{option} demos.npz."
    )
    if path.is_file() and (path.suffix.lower() in _RECORDING_SUFFIXES or not zipfile.is_zipfile(path)):
        raise ValidationError(how)
    try:
        return DemoSet.load(str(path))
    except ArtifactError as exc:
        if "not a bayeskino artifact" in str(exc):  # a plain .npz, e.g. a recording
            raise ValidationError(how) from None
        raise
