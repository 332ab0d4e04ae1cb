"""The `sacrum-train` command line: thin commands over the sacrum_train library."""

from __future__ import annotations

import typer

from sacrum_data.cli.common import make_app
from sacrum_train import __version__
from sacrum_train.cli import commands, navigate, predict, tables

app = make_app(
    "sacrum-train",
    "Train and evaluate the sacrum navigation agents of Hase et al. (2020) on a grid dataset.",
    __version__,
)


@app.command("device")
def device() -> None:
    """Show the torch version and the device training would use (CUDA when present, else CPU)."""
    import torch

    cuda = torch.cuda.is_available()
    name = torch.cuda.get_device_name(0) if cuda else "cpu"
    typer.echo(
        f"sacrum-train {__version__}, torch {torch.__version__}, device: {'cuda' if cuda else 'cpu'} ({name})"
    )


commands.register(app)
tables.register(app)
navigate.register(app)
predict.register(app)


def main() -> None:
    """Entry point of the `sacrum-train` console script."""
    app()
