"""`sacrum-data ingest`: raw recordings to a versioned grid dataset."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from sacrum_data.cli.common import reporting_errors, usage_errors
from sacrum_data.ingest.settings import IngestConfig, Sampling

_help = IngestConfig.help


def ingest(
    raw: Annotated[Path, typer.Argument(help="Folder of subject folders (RAW/<subject_id>/ video + poses).")],
    out: Annotated[Path, typer.Option("--out", "-o", help="The dataset folder to create or update.")],
    sweeps: Annotated[int | None, typer.Option(help=_help("sweeps"))] = None,
    sampling: Annotated[Sampling, typer.Option(help=_help("sampling"))] = Sampling.NEAREST,
    allow_repeat: Annotated[bool, typer.Option(help=_help("allow_repeat"))] = False,
    strict_bins: Annotated[bool, typer.Option(help=_help("strict_bins"))] = False,
    frame_size: Annotated[str, typer.Option(help=_help("frame_size_hw"))] = "272x258",
    pose_topic: Annotated[str | None, typer.Option(help=_help("pose_topic"))] = None,
    pose_frames: Annotated[str | None, typer.Option(help=_help("pose_frames"))] = None,
    pose_transform: Annotated[str | None, typer.Option(help=_help("pose_transform"))] = None,
    reverse_rows: Annotated[bool | None, typer.Option(help=_help("reverse_rows"))] = None,
    flip_cols: Annotated[bool | None, typer.Option(help=_help("flip_cols"))] = None,
    accept_sync: Annotated[bool, typer.Option(help=_help("accept_sync"))] = False,
    video_latency_ms: Annotated[float | None, typer.Option(help=_help("video_latency_ms"))] = None,
    max_pose_gap_ms: Annotated[float, typer.Option(help=_help("max_pose_gap_ms"))] = 500.0,
    jobs: Annotated[int, typer.Option("--jobs", "-j", help="Subjects in parallel (0: one per core).")] = 0,
    force: Annotated[bool, typer.Option(help="Re-ingest subjects whose recordings did not change.")] = False,
    fail_fast: Annotated[
        bool,
        typer.Option(
            help="Stop at the first subject that fails and write nothing (default: write the others)."
        ),
    ] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bars.")] = False,
) -> None:
    """Ingest raw recordings into a grid dataset: new subjects are added, unchanged ones skipped.

    A subject that fails is left out and listed at the end (exit code 1); the others are written, and a
    rerun retries the failed ones.
    """
    from sacrum_data.cli.progress import SubjectProgress
    from sacrum_data.cli.render import print_failures, print_ingest_summary
    from sacrum_data.ingest.pipeline import ingest_raw
    from sacrum_data.ingest.settings import parse_frame_pair, parse_size_hw

    with usage_errors():
        config = IngestConfig(
            sweeps=sweeps,
            sampling=sampling,
            allow_repeat=allow_repeat,
            strict_bins=strict_bins,
            frame_size_hw=parse_size_hw(frame_size),
            pose_topic=pose_topic,
            pose_frames=parse_frame_pair(pose_frames),
            pose_transform=pose_transform,
            reverse_rows=reverse_rows,
            flip_cols=flip_cols,
            accept_sync=accept_sync,
            max_pose_gap_ms=max_pose_gap_ms,
            video_latency_ms=video_latency_ms,
        )
    with reporting_errors(), SubjectProgress(quiet=quiet, unit="frames") as progress:
        result = ingest_raw(
            raw, out, config, jobs=jobs or None, force=force, fail_fast=fail_fast, on_progress=progress.update
        )
    print_ingest_summary(result)
    if result.failed:
        print_failures(result.failed)
        raise typer.Exit(1)
