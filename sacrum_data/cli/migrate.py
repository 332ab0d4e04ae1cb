"""`sacrum-data migrate`: a dataset of an older format version written anew in this one."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from sacrum_data.cli.common import dataset_folder, reporting_errors


def migrate(
    grids: Annotated[
        Path | None, typer.Argument(help="A grid dataset folder (default: ./grids).", show_default=False)
    ] = None,
) -> None:
    """Write a dataset of an older format version as a new version in this one (frames are hard-linked,
    labels and splits kept); a dataset already in this format is left as it is."""
    grids = dataset_folder(grids, "sacrum-data migrate")
    from sacrum_data import __version__
    from sacrum_data.dataset.migrate import migrate_dataset

    with reporting_errors():
        result = migrate_dataset(grids, tool_version=__version__)
    if not result.migrated:
        typer.echo(f"{grids}: already format {result.to_format_version}, version {result.version[:12]}")
        return
    typer.echo(
        f"{grids}: migrated format {result.from_format_version} -> {result.to_format_version}, "
        f"version {result.version[:12]}: rewrote {', '.join(result.rewritten)}, "
        f"kept {result.linked} files (hard-linked, not copied)"
    )
