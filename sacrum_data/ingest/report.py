"""What ingest did: per subject (printed in the summary table) and per run."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from sacrum_data.dataset import StagedSubject, SubjectGrid
from sacrum_data.ingest.clock.result import SyncResult


@dataclass(frozen=True)
class SubjectReport:
    """What ingest did with one subject."""

    subject_id: str
    n_video_frames: int
    n_posed_frames: int
    n_outside_poses: int
    n_unposed_inside: int
    sync: SyncResult
    n_sweeps: int
    repeated_bins: int
    crop: list[int]
    crop_detected: bool
    pose_source: str
    pose_start_ns: int
    """First pose stamp: the clock offset is shown relative to it."""
    notes: tuple[str, ...] = ()
    outside_bins: int = 0
    """Bins short of distinct frames that took the nearest ones past their edges."""
    max_outside_mm: float = 0.0
    """How far past its bin's edge the furthest of those frames lies, mm."""


@dataclass(frozen=True)
class SubjectOutcome:
    """A subject's grid and its report, as returned from a worker process."""

    grid: SubjectGrid
    report: SubjectReport


@dataclass(frozen=True)
class StagedOutcome:
    """A subject staged into the new version's staging folder and its report (what a worker returns)."""

    staged: StagedSubject
    report: SubjectReport


@dataclass(frozen=True)
class SubjectFailure:
    """A subject that could not be ingested (or imported), with the one-line reason."""

    subject_id: str
    reason: str


@dataclass(frozen=True)
class IngestResult:
    """What one ingest run did."""

    out: Path
    version: str | None
    reports: tuple[SubjectReport, ...]
    skipped: tuple[str, ...] = ()
    labels_dropped: tuple[str, ...] = ()
    failed: tuple[SubjectFailure, ...] = ()
    """Subjects left out of the new version (a rerun retries them: they are not in the dataset)."""
