"""How command results are shown: tables on the terminal."""

from __future__ import annotations

from collections.abc import Sequence

import typer
from rich.console import Console
from rich.table import Table

from sacrum_data.ingest.report import IngestResult, SubjectFailure


def print_ingest_summary(result: IngestResult) -> None:
    """One row per ingested subject, then what was skipped and the new version."""
    console = Console()
    if result.reports:
        table = Table(title=f"ingested into {result.out}")
        for name in ("subject", "frames", "posed", "sweeps", "clock", "video start", "residual", "conf."):
            table.add_column(name, overflow="fold")
        for r in result.reports:
            table.add_row(
                r.subject_id,
                str(r.n_video_frames),
                str(r.n_posed_frames),
                str(r.n_sweeps),
                r.sync.method.value,
                f"{(r.sync.offset_ns - r.pose_start_ns) * 1e-9:+.3f} s",
                f"{r.sync.residual_ms:.1f} ms",
                f"{r.sync.confidence:.2f}",
            )
        console.print(table)
        console.print(
            "video start: presentation time 0 on the robot clock by the offset at the first sweep's first "
            "frame, relative to the first pose; residual: spread around one offset"
        )
        for r in result.reports:
            for note in r.notes:
                console.print(f"  {r.subject_id}: {note}", highlight=False)
            if r.outside_bins:
                line = describe_outside_bins(r.outside_bins, r.max_outside_mm)
                console.print(f"  {r.subject_id}: {line}", highlight=False)
            if r.repeated_bins:
                console.print(f"  {r.subject_id}: {describe_repeated_bins(r.repeated_bins)}", highlight=False)
    if result.skipped:
        console.print(f"unchanged, skipped: {', '.join(result.skipped)}", highlight=False)
    if result.labels_dropped:
        console.print(
            f"recordings changed, labels dropped: {', '.join(result.labels_dropped)}", highlight=False
        )
    version = result.version[:12] if result.version else "unchanged"
    console.print(f"dataset {result.out}: version {version}", highlight=False)


def describe_outside_bins(n_bins: int, max_outside_mm: float) -> str:
    """'3 bins take frames past their edge (max 1.2 mm)': bins short of distinct frames (`ingest`, `info`)."""
    takes = "bin takes frames past its edge" if n_bins == 1 else "bins take frames past their edge"
    return f"{n_bins} {takes} (max {max_outside_mm:.1f} mm)"


def describe_repeated_bins(n_bins: int) -> str:
    """'2 bins hold repeated frames': bins short even of frames past their edges (`ingest`, `info`)."""
    return f"{n_bins} {'bin holds' if n_bins == 1 else 'bins hold'} repeated frames (too few distinct ones)"


def print_failures(failed: Sequence[SubjectFailure]) -> None:
    """The subjects that failed, on stderr: a heading, then one `error:` line per subject with its reason."""
    subjects, are = ("subjects", "are") if len(failed) > 1 else ("subject", "is")
    typer.secho(
        f"{len(failed)} {subjects} failed and {are} not in the dataset; fix and run the same command "
        "again (unchanged subjects are skipped):",
        fg=typer.colors.RED,
        err=True,
    )
    for failure in failed:
        reason = " ".join(failure.reason.split())
        typer.secho(f"error: {failure.subject_id}: {reason}", fg=typer.colors.RED, err=True)
