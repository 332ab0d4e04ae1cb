"""The `sacrum-data` command line: thin commands over the sacrum_data library."""

from __future__ import annotations

from sacrum_data import __version__
from sacrum_data.cli import datasets, ingest, labels, legacy, migrate, synth
from sacrum_data.cli.common import make_app

app = make_app(
    "sacrum-data",
    "Turn robot-tracked ultrasound recordings of the lower back into versioned grid datasets.",
    __version__,
)
app.command("synth", no_args_is_help=True)(synth.synth)
app.command("ingest", no_args_is_help=True)(ingest.ingest)
app.command("inspect", no_args_is_help=True)(datasets.inspect)
app.command("info")(datasets.info)
app.command("validate")(datasets.validate)
app.command("migrate")(migrate.migrate)
app.command("import-legacy", no_args_is_help=True)(legacy.import_legacy)
app.command("export-legacy")(legacy.export_legacy)
app.command("label")(labels.label)
app.command("split")(labels.split)
app.command("sheet")(labels.sheet)


def main() -> None:
    """Entry point of the `sacrum-data` console script."""
    app()
