"""`sacrum-train predict`: a run's stop classifier's P(sacrum) per bin, the table the labelling page reads."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer


def predict(
    run: Annotated[
        Path,
        typer.Argument(help="A classifier or ms-dqn run folder (its stop classifier).", show_default=False),
    ],
    grids: Annotated[
        Path | None, typer.Argument(help="A grid dataset folder (default: ./grids).", show_default=False)
    ] = None,
    out: Annotated[
        Path | None,
        typer.Option(
            "--out",
            "-o",
            help="The table to write (default: RUN/predictions/<dataset folder name>.parquet).",
            show_default=False,
        ),
    ] = None,
    device: Annotated[str, typer.Option(help="auto, cpu or cuda.")] = "auto",
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress lines.")] = False,
) -> None:
    """Write P(sacrum) of every bin (the mean over its frames) for `sacrum-data label --suggest`."""
    from sacrum_data.cli.common import dataset_folder, reporting_errors

    grids = dataset_folder(grids, f"sacrum-train predict {run}")

    def show(subject_id: str, done: int, total: int) -> None:
        if not quiet:
            typer.echo(f"  {subject_id} ({done}/{total})", err=True)

    with reporting_errors():
        from sacrum_train.predict import predict_dataset

        written = predict_dataset(run, grids, out, device=device, progress=show)
    typer.echo(
        f"wrote {written.path}: {written.n_bins} bins of {written.n_subjects} subjects, model run "
        f"{written.run_id}, threshold {written.threshold:g} ({written.wall_s:.1f} s)"
    )
    typer.echo(f"next: sacrum-data label {grids} --suggest {written.path}")


def register(app: typer.Typer) -> None:
    """Add `predict` to the sacrum-train app."""
    app.command("predict", no_args_is_help=True)(predict)
