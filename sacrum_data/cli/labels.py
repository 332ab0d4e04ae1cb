"""`sacrum-data label`, `split` and `sheet`: sacrum labels, subject splits and contact sheets."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from sacrum_data.cli.common import dataset_folder, reporting_errors, usage_errors
from sacrum_data.errors import ConfigError

_GRIDS = Annotated[
    Path | None, typer.Argument(help="A grid dataset folder (default: ./grids).", show_default=False)
]


def label(
    grids: _GRIDS = None,
    subject: Annotated[
        str | None,
        typer.Option(help="The subject to label (--set, --clear); with --export or --from-truth: only it."),
    ] = None,
    set_bins: Annotated[
        str | None,
        typer.Option(
            "--set",
            help="The subject's sacrum bins as 'row,col row,col ...'; every other bin becomes not-sacrum.",
        ),
    ] = None,
    clear: Annotated[bool, typer.Option("--clear", help="Make every bin of the subject unlabelled.")] = False,
    from_csv: Annotated[
        Path | None,
        typer.Option(
            "--from", help="Set the bins listed in a CSV: subject,row,col,is_sacrum (0/1/true/false)."
        ),
    ] = None,
    export: Annotated[
        Path | None, typer.Option(help="Write every labelled bin to this CSV (no new version).")
    ] = None,
    from_truth: Annotated[
        Path | None,
        typer.Option(help="Label every subject from a synthetic cohort's hidden truth (RAW/_truth)."),
    ] = None,
    annotator: Annotated[
        str | None, typer.Option(help="Who labels (stored with every label); default: your user name.")
    ] = None,
    suggest: Annotated[
        Path | None,
        typer.Option(
            help="A predictions table of `sacrum-train predict` (or its run folder, holding "
            "predictions/<dataset>.parquet): the page shows its P(sacrum) and suggested bins.",
        ),
    ] = None,
    accept_above: Annotated[
        float | None,
        typer.Option(
            help="With --suggest, no page: label every unlabelled subject from the predictions, bins with "
            "P(sacrum) >= this sacrum (source: model).",
        ),
    ] = None,
    host: Annotated[str, typer.Option(help="The labelling page: the address to listen on.")] = "127.0.0.1",
    port: Annotated[int, typer.Option(help="The labelling page: the port (0: a free one).")] = 0,
    no_browser: Annotated[
        bool, typer.Option("--no-browser", help="The labelling page: print its address, open no browser.")
    ] = False,
) -> None:
    """Label sacrum bins: with no mode option, on the labelling page; each save or run makes one version."""
    grids = dataset_folder(grids, "sacrum-data label")
    from sacrum_data.labels import LabelMode, LabelRequest, export_labels, label_dataset, parse_bin_list

    given = {"--set": set_bins is not None, "--clear": clear, "--from": from_csv, "--export": export}
    modes = {**given, "--from-truth": from_truth, "--accept-above": accept_above is not None}
    chosen = [name for name, value in modes.items() if value]
    with usage_errors():
        _check_suggest(chosen, suggest)
    if not chosen and subject is None:
        _serve_page(grids, host, port, annotator, suggest, open_browser=not no_browser)
        return
    with usage_errors():
        _check_mode(chosen, subject)
    with reporting_errors():
        if export is not None:
            n_rows = export_labels(grids, export, subject)
            typer.echo(f"wrote {n_rows} labelled bins of {grids} to {export}")
            return
        modes_of = {"--set": LabelMode.SET, "--clear": LabelMode.CLEAR, "--from": LabelMode.CSV}
        mode = modes_of.get(chosen[0], LabelMode.MODEL if accept_above is not None else LabelMode.TRUTH)
        bins = parse_bin_list(set_bins) if set_bins is not None else ()
        path = from_csv or from_truth or suggest
        request = LabelRequest(mode, subject, bins, path, annotator, accept_above=accept_above)
        result = label_dataset(grids, request)
    stamp = result.stamp
    model = f", model run {stamp.model.run_id} at {stamp.model.threshold:g}" if stamp.model else ""
    typer.echo(
        f"labelled {', '.join(result.subjects)}: {result.n_sacrum} sacrum, {result.n_not_sacrum} not sacrum, "
        f"{result.n_cleared} cleared ({stamp.source}, by {stamp.annotator}{model})"
    )
    for note in result.notes:
        typer.echo(f"  {note}")
    typer.echo(f"dataset {grids}: version {result.version[:12]} (was {result.parent_version[:12]})")


def _check_suggest(chosen: list[str], suggest: Path | None) -> None:
    """--suggest serves the page with suggestions, or with --accept-above labels from them; --accept-above
    needs it.

    Raises:
        ConfigError: --accept-above without --suggest, or --suggest with another mode (exit code 2).
    """
    if "--accept-above" in chosen and suggest is None:
        raise ConfigError("--accept-above labels from the predictions given by --suggest: give both")
    others = [name for name in chosen if name != "--accept-above"]
    if suggest is not None and others:
        raise ConfigError(f"--suggest goes with the labelling page or --accept-above, not {' '.join(others)}")


def _check_mode(chosen: list[str], subject: str | None) -> None:
    """Exactly one mode, or none and no --subject (the labelling page); what each mode needs besides is
    the library's to check (exit code 1, as its other errors).

    Raises:
        ConfigError: another number of modes (a usage error: exit code 2).
    """
    if len(chosen) != 1:
        given = [*chosen, *([f"--subject {subject}"] if subject is not None else [])]
        raise ConfigError(
            f"give exactly one of --set, --clear, --from, --export, --from-truth, --accept-above, or none "
            f"of them and no --subject for the labelling page (got {' '.join(given)})"
        )


def _serve_page(
    grids: Path, host: str, port: int, annotator: str | None, suggest: Path | None, *, open_browser: bool
) -> None:
    import webbrowser

    from sacrum_data.labels.page import LabelServer, PageConfig

    with reporting_errors():
        server = LabelServer(grids, PageConfig(host, port, annotator, suggest=suggest))
    typer.echo(f"labelling page for {grids}: {server.url}")
    if server.suggestions is not None:
        found = server.suggestions
        typer.echo(
            f"suggestions of model run {found.model.run_id} (threshold {found.model.threshold:g}) from "
            f"{found.path} for {len(found.subjects)} subjects, the most uncertain first"
        )
        for note in found.notes:
            typer.echo(f"  {note}")
    typer.echo("Ctrl-C stops the server (save first: unsaved edits live in the page only)")
    if open_browser:
        webbrowser.open(server.url)
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        typer.echo("stopped")
    finally:
        server.server_close()


def split(
    grids: _GRIDS = None,
    *,
    val: Annotated[str, typer.Option(help="Validation subjects: a count drawn at random, or ids 'A,B'.")],
    test: Annotated[str, typer.Option(help="Test subjects: a count drawn at random, or ids 'C,D'.")],
    seed: Annotated[int, typer.Option(help="Seed of the random draw (the same seed, the same split).")] = 0,
) -> None:
    """Split the subjects into train, val and test (stored in subjects.parquet; replaces a split)."""
    grids = dataset_folder(grids, "sacrum-data split")
    from sacrum_data.dataset import Split
    from sacrum_data.labels import SplitRequest, parse_subject_choice, split_dataset

    with reporting_errors():
        request = SplitRequest(parse_subject_choice(val), parse_subject_choice(test), seed)
        result = split_dataset(grids, request)
    for name in Split:
        members = result.members(name)
        typer.echo(f"{name:>5}: {len(members)}" + (f"  {' '.join(members)}" if members else ""))
    if result.replaced:
        typer.echo("the previous split was replaced (see the history in `sacrum-data info`)")
    typer.echo(f"dataset {grids}: version {result.version[:12]} (was {result.parent_version[:12]})")


def sheet(
    grids: _GRIDS = None,
    *,
    subject: Annotated[str, typer.Option(help="The subject to show.")],
    out: Annotated[Path | None, typer.Option(help="The PNG to write; default: SUBJECT.png.")] = None,
    slot: Annotated[
        int | None, typer.Option(help="Which frame of each bin to show; default: the middle one.")
    ] = None,
    thumb_height: Annotated[int, typer.Option(help="Thumbnail height, pixels.")] = 64,
) -> None:
    """Write a contact sheet of one subject's grid: thumbnails, row and column numbers, sacrum outlined."""
    grids = dataset_folder(grids, "sacrum-data sheet")
    from sacrum_data.labels import SheetConfig, write_sheet

    with reporting_errors():
        info = write_sheet(grids, subject, out or Path(f"{subject}.png"), SheetConfig(thumb_height, slot))
    labelled = f"{info.n_sacrum} sacrum bins outlined" if info.n_labelled else "unlabelled"
    layout = info.layout
    typer.echo(f"wrote {info.path} ({layout.width} x {layout.height} px, slot {info.slot}, {labelled})")
