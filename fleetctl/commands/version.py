"""``fleetctl version`` and ``fleetctl --version``: the package's version."""

from __future__ import annotations

from typing import Annotated

import typer

from fleetctl import __version__

__all__ = ["VersionOpt", "version"]


def version() -> None:
    """Print fleetctl's version."""
    typer.echo(__version__)


def _print_version(value: bool) -> None:
    if value:
        typer.echo(__version__)
        raise typer.Exit()


VersionOpt = Annotated[
    bool, typer.Option("--version", callback=_print_version, is_eager=True, help="Print the version and exit.")
]
