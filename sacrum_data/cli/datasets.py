"""`sacrum-data inspect`, `info` and `validate`: look at recordings and datasets."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from sacrum_data.cli.common import dataset_folder, reporting_errors, usage_errors

if TYPE_CHECKING:
    from sacrum_data.dataset import Dataset
    from sacrum_data.ingest.inspection import Inspection
    from sacrum_data.records import PoseCandidate

_MAX_TF_LISTED = 10


def inspect(
    path: Annotated[
        Path,
        typer.Argument(
            help="A subject folder, a raw folder (every subject in it), or a bare recording: a .bag, "
            ".mcap or .db3 file, a rosbag2 folder, a PLUS sequence."
        ),
    ],
    pose_topic: Annotated[
        str | None, typer.Option(help="The probe pose topic, if there are several.")
    ] = None,
    pose_frames: Annotated[
        str | None, typer.Option(help="PARENT,CHILD frames of a TF pose chain, if the probe's is not found.")
    ] = None,
    pose_transform: Annotated[
        str | None, typer.Option(help="The probe pose's transform in a PLUS sequence, if several move.")
    ] = None,
) -> None:
    """Show what ingest would read: topics, pose candidates, the probe's pose, frames, sweeps, clock, crop."""
    from sacrum_data.ingest.inspection import inspect_path
    from sacrum_data.ingest.settings import IngestConfig, parse_frame_pair

    with usage_errors():
        config = IngestConfig(
            pose_topic=pose_topic, pose_frames=parse_frame_pair(pose_frames), pose_transform=pose_transform
        )
    failed = False
    with reporting_errors():
        for found in inspect_path(path, config):
            _print_inspection(found)
            failed |= bool(found.problems)
    if failed:
        raise typer.Exit(1)


def _print_inspection(found: Inspection) -> None:
    from sacrum_data.sources.tf import TfChainCandidate

    poses = found.poses
    typer.echo(f"{found.name}  ({found.path})")
    if found.video:
        typer.echo(f"  frames: {found.video}" + (f", {found.n_frames} decoded" if found.n_frames else ""))
    typer.echo(f"  poses:  {poses.recording.name}, {poses.span_s:.1f} s")
    for t in poses.topics:
        typer.echo(f"    {t.topic}  {t.msgtype}  {t.count}")
    typer.echo("  pose candidates:")
    shown = [c for c in poses.candidates if _listed(c, poses.candidates)]
    for c in shown:
        state = "moving" if c.moving else "static"
        span = f"  {(c.count - 1) / c.rate_hz:.1f} s" if c.rate_hz > 0 else ""
        probe = "  chain end" if isinstance(c, TfChainCandidate) and c.probe else ""
        typer.echo(f"    {c.label}  {c.msgtype}  {c.count} msgs  {c.rate_hz:.1f} Hz  {state}{span}{probe}")
    if hidden := len(poses.candidates) - len(shown):
        typer.echo(f"    and {hidden} other TF chains (name one with --pose-frames PARENT,CHILD)")
    if poses.chosen is not None:
        typer.echo(f"  probe pose: {poses.chosen.label}: {poses.why}")
    if poses.n_poses:
        typer.echo(f"    {poses.n_poses} poses over {poses.track_s:.1f} s of stamps")
    for note in poses.notes:
        typer.echo(f"    note: {note}")
    for line in poses.sweeps:
        typer.echo(f"  sweep {line}")
    if found.sync:
        typer.echo(f"  clock: {found.sync}")
        typer.echo(f"  crop: {found.crop}")
    if found.latency:
        typer.echo(f"  latency: {found.latency}")
    for problem in found.problems:
        typer.secho(f"  problem: {problem}", fg=typer.colors.RED)


def _listed(candidate: PoseCandidate, candidates: Sequence[PoseCandidate]) -> bool:
    """Every candidate of a small tree; of a robot's (over 10 TF chains) the probe chains only."""
    from sacrum_data.records import PoseKind
    from sacrum_data.sources.tf import TfChainCandidate

    if candidate.kind != PoseKind.TF or (isinstance(candidate, TfChainCandidate) and candidate.probe):
        return True
    return sum(c.kind == PoseKind.TF for c in candidates) <= _MAX_TF_LISTED


def info(
    grids: Annotated[
        Path | None, typer.Argument(help="A grid dataset folder (default: ./grids).", show_default=False)
    ] = None,
) -> None:
    """Show a dataset's subjects, shapes, version and history."""
    grids = dataset_folder(grids, "sacrum-data info")
    from sacrum_data.labels import describe_dataset

    with reporting_errors():
        overview = describe_dataset(grids)
    ds = overview.dataset
    rows, cols, k = ds.grid_shape
    height, width = ds.frame_shape[:2]
    typer.echo(f"{grids}: version {ds.version[:12]}, {len(ds.subject_ids)} subjects")
    typer.echo(f"  grid {rows} x {cols} bins x {k} frames, frames {height} x {width} uint8")
    _print_format_notes(ds)
    totals = overview.labels
    origins = [f"{totals.by_hand} by hand"] + [
        f"{n} from model run {run}" for run, n in totals.by_model.items()
    ]
    origins += [f"{n} from {source}" for source, n in totals.other.items()]
    typer.echo(f"  labels: {totals.total} bins: {', '.join(origins)}")
    _print_killed_writes(grids)
    for subject in overview.subjects:
        typer.echo(
            f"  {subject.subject_id}: split {subject.split or '-'}, clock {subject.sync_method}, "
            f"{subject.n_labelled}/{subject.n_bins} bins labelled, {subject.n_sacrum} sacrum"
        )
        for p in subject.provenance:
            when = f"{p.last_labelled_at:%Y-%m-%d %H:%M} UTC" if p.last_labelled_at else "?"
            model = f" (model run {p.model.run_id}, threshold {p.model.threshold:g})" if p.model else ""
            typer.echo(f"    labels: {p.n_bins} bins {p.source} by {p.annotator}{model}, last {when}")
    typer.echo("history:")
    for entry in overview.history:
        typer.echo(f"  {entry.when}  {entry.action}  {entry.version[:12]}  {entry.summary}")
        if entry.action in ("label", "split"):
            shown = {k: v for k, v in entry.parameters.items() if k not in ("labelled_at", "bins")}
            typer.echo(f"    {', '.join(f'{k}: {v}' for k, v in shown.items())}")


def _print_format_notes(dataset: Dataset) -> None:
    """An older format version, and the bins that take frames from past their edges or repeat them."""
    from sacrum_data.cli.render import describe_outside_bins, describe_repeated_bins
    from sacrum_data.dataset import FORMAT_VERSION

    if dataset.format_version != FORMAT_VERSION:
        typer.echo(
            f"  format version {dataset.format_version}, read as {FORMAT_VERSION}; "
            f"`sacrum-data migrate {dataset.root}` writes it as {FORMAT_VERSION}"
        )
    flagged = dataset.bins[dataset.bins.frames_outside > 0]
    if len(flagged):
        subjects = ", ".join(sorted(set(flagged.subject_id)))
        typer.echo(f"  {describe_outside_bins(len(flagged), flagged.outside_mm.max())}, in {subjects}")
    repeated = dataset.bins[dataset.bins.repeated]
    if len(repeated):
        subjects = ", ".join(sorted(set(repeated.subject_id)))
        typer.echo(f"  {describe_repeated_bins(len(repeated))}, in {subjects}")


def validate(
    grids: Annotated[
        Path | None, typer.Argument(help="A grid dataset folder (default: ./grids).", show_default=False)
    ] = None,
) -> None:
    """Check schemas, shapes and every file's hash; list every problem found."""
    grids = dataset_folder(grids, "sacrum-data validate")
    from sacrum_data.dataset import validate_dataset

    with reporting_errors():
        problems = validate_dataset(grids)
    _print_killed_writes(grids)
    if not problems:
        typer.echo(f"{grids}: valid")
        return
    for problem in problems:
        typer.secho(f"{problem.file}: {problem.message}", fg=typer.colors.RED, err=True)
    typer.secho(f"{len(problems)} problems in {grids}", fg=typer.colors.RED, err=True)
    raise typer.Exit(1)


def _print_killed_writes(grids: Path) -> None:
    from sacrum_data.dataset import killed_staging

    for folder in killed_staging(grids):
        typer.echo(f"  note: '{folder}' was left by a write that was killed; the next write removes it")
