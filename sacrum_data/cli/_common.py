"""What every command shares: turning library errors into one line and an exit code."""

from __future__ import annotations

import sys
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import typer

from sacrum_data.errors import SacrumDataError


@dataclass
class CliState:
    """Options of the root command that every subcommand honours."""

    debug: bool = False


state = CliState()


@contextmanager
def reporting_errors() -> Iterator[None]:
    """Print a SacrumDataError as one red line on stderr and exit with code 1 (traceback with --debug)."""
    try:
        yield
    except SacrumDataError as error:
        if state.debug:
            raise
        typer.secho(f"error: {error}", fg=typer.colors.RED, err=True)
        raise typer.Exit(1) from None
    except KeyboardInterrupt:
        typer.secho("interrupted", fg=typer.colors.RED, err=True)
        sys.exit(130)
