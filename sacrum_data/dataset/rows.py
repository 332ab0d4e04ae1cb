"""A subject's rows, built in one place: the subjects row, the bins and frames tables, its sources.

Ingest, the legacy import and the tests' factories all describe a subject with these records and get
the `SubjectGrid` that the writer takes from `subject_grid`, so the tables' columns, their order and
their dtypes are written down once (the Arrow schemas in `schema.py` are what they must match).
"""

from __future__ import annotations

import datetime as dt
import hashlib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pandas as pd

from sacrum_data.dataset.hashing import hash_file


@dataclass(frozen=True)
class SourceFile:
    """One raw file a subject's grid was built from."""

    path: str
    sha256: str
    bytes: int


@dataclass(frozen=True)
class SubjectGrid:
    """What ingest (or a legacy import) produces for one subject, ready to be written.

    Attributes:
        frames: [rows, cols, frames_per_bin, height, width] uint8.
        subject: the subjects.parquet row without subject_id and split (split may be given);
            source_hash may be left out (it is taken from `source_hash`).
        bins: bins.parquet rows without subject_id; label columns may be left out (= unlabelled).
        frame_rows: frames.parquet rows without subject_id.
    """

    subject_id: str
    frames: npt.NDArray[np.uint8]
    subject: dict[str, Any]
    bins: pd.DataFrame
    frame_rows: pd.DataFrame
    sources: tuple[SourceFile, ...]
    source_hash: str
    parameters: dict[str, Any] = field(default_factory=dict)


def source_hash(sources: Iterable[SourceFile]) -> str:
    """One hash for all of a subject's input files: their relative paths and contents.

    A rerun of ingest or of the legacy import skips a subject whose hash is unchanged.
    """
    digest = hashlib.sha256()
    for source in sorted(sources, key=lambda s: s.path):
        digest.update(f"{source.path}\0{source.sha256}\n".encode())
    return digest.hexdigest()


def source_files(folder: Path, files: Iterable[Path]) -> tuple[SourceFile, ...]:
    """Every given file with its hash and size, its path relative to `folder` (a subject folder)."""
    return tuple(SourceFile(str(p.relative_to(folder)), hash_file(p), p.stat().st_size) for p in files)


def _utc_now() -> dt.datetime:
    return dt.datetime.now(dt.UTC)


@dataclass(frozen=True)
class SubjectRow:
    """The subjects.parquet row of one subject (its id, split and source hash are added by the writer)."""

    source: str
    """Where it came from: the subject folder's name, or 'legacy'."""
    n_video_frames: int
    n_posed_frames: int
    n_dropped_no_pose: int
    n_sweeps: int
    frames_per_bin_repeated: int
    """Bins holding a frame more than once."""
    sync_method: str
    sync_offset_ns: int | None
    sync_residual_ms: float | None
    sync_confidence: float | None
    crop: list[int] | None
    """[x, y, w, h] of the image on the screen capture; None where there was no screen."""
    flags: list[str]
    ingested_at: dt.datetime = field(default_factory=_utc_now)

    def as_dict(self) -> dict[str, Any]:
        """The row as the writer takes it (`SubjectGrid.subject`), columns in the table's order."""
        return {name: getattr(self, name) for name in self.__dataclass_fields__}


@dataclass(frozen=True)
class BinRows:
    """The bins.parquet rows of one subject, as [rows, cols] arrays (bin (r, c) at [r, c])."""

    center_mm: npt.NDArray[np.float64]
    """[rows, cols, 3] the bin's centre, mm."""
    n_candidates: npt.NDArray[np.integer[Any]]
    """[rows, cols] distinct frames the bin could take."""
    repeated: npt.NDArray[np.bool_]
    """[rows, cols] whether the bin holds a frame more than once."""
    labels: Mapping[str, Any] | None = None
    """Label columns, flat in bin order (is_sacrum, label_source, ...); None: unlabelled."""
    frames_outside: npt.NDArray[np.integer[Any]] | None = None
    """[rows, cols] stored frames lying past the bin's edges (a short bin's); None: 0 everywhere."""
    outside_mm: npt.NDArray[np.float64] | None = None
    """[rows, cols] how far the furthest of them lies past the edge; None: 0.0 everywhere."""

    def table(self) -> pd.DataFrame:
        """The rows, without subject_id."""
        rows, cols = self.repeated.shape
        r, c = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
        outside = np.zeros((rows, cols)) if self.frames_outside is None else self.frames_outside
        outside_mm = np.zeros((rows, cols)) if self.outside_mm is None else self.outside_mm
        return pd.DataFrame(
            {
                "row": r.reshape(-1).astype(np.int16),
                "col": c.reshape(-1).astype(np.int16),
                "center_x_mm": self.center_mm[..., 0].reshape(-1),
                "center_y_mm": self.center_mm[..., 1].reshape(-1),
                "center_z_mm": self.center_mm[..., 2].reshape(-1),
                "n_candidates": self.n_candidates.reshape(-1).astype(np.int32),
                "repeated": self.repeated.reshape(-1),
                "frames_outside": np.asarray(outside).reshape(-1).astype(np.int32),
                "outside_mm": np.asarray(outside_mm, dtype=np.float64).reshape(-1),
                **(self.labels or {}),
            }
        )


@dataclass(frozen=True)
class FrameRows:
    """The frames.parquet rows of one subject, as [rows, cols, frames_per_bin] arrays (slot s of bin
    (r, c) at [r, c, s])."""

    source_frame_index: npt.NDArray[np.integer[Any]]
    """Index (or number) of the stored frame in its source."""
    timestamp_ns: npt.NDArray[np.int64]
    """Robot-clock time of the frame."""
    position_mm: npt.NDArray[np.float64]
    """[..., 3] probe position at the frame's time."""
    quat_xyzw: npt.NDArray[np.float64]
    """[..., 4] probe orientation, x, y, z, w."""
    sweep_index: npt.NDArray[np.integer[Any]]
    """Row of the sweep the frame was recorded in."""
    along_sweep_mm: npt.NDArray[np.float64]
    """Distance along its sweep."""
    distance_to_center_mm: npt.NDArray[np.float64]
    """Distance from its bin's centre."""

    def table(self) -> pd.DataFrame:
        """The rows, without subject_id."""
        rows, cols, k = self.timestamp_ns.shape
        rr, cc, ss = np.meshgrid(np.arange(rows), np.arange(cols), np.arange(k), indexing="ij")
        position = self.position_mm.reshape(-1, 3)
        quat = self.quat_xyzw.reshape(-1, 4)
        return pd.DataFrame(
            {
                "row": rr.reshape(-1).astype(np.int16),
                "col": cc.reshape(-1).astype(np.int16),
                "slot": ss.reshape(-1).astype(np.int8),
                "source_frame_index": self.source_frame_index.reshape(-1).astype(np.int64),
                "timestamp_ns": self.timestamp_ns.reshape(-1).astype(np.int64),
                "x_mm": position[:, 0],
                "y_mm": position[:, 1],
                "z_mm": position[:, 2],
                "qx": quat[:, 0],
                "qy": quat[:, 1],
                "qz": quat[:, 2],
                "qw": quat[:, 3],
                "sweep_index": self.sweep_index.reshape(-1).astype(np.int16),
                "along_sweep_mm": self.along_sweep_mm.reshape(-1),
                "distance_to_center_mm": self.distance_to_center_mm.reshape(-1),
            }
        )


def subject_grid(
    subject_id: str,
    frames: npt.NDArray[np.uint8],
    subject: SubjectRow,
    bins: BinRows,
    frame_rows: FrameRows,
    sources: Sequence[SourceFile],
    parameters: Mapping[str, Any] | None = None,
) -> SubjectGrid:
    """One subject's grid as the writer takes it; its source hash is computed from `sources`.

    Args:
        subject_id: the subject's id.
        frames: [rows, cols, frames_per_bin, height, width] uint8.
        subject: its subjects row.
        bins: its bins.
        frame_rows: its stored frames.
        sources: the raw files it was built from.
        parameters: how it was built (stored in the manifest's provenance).
    """
    files = tuple(sources)
    return SubjectGrid(
        subject_id,
        frames,
        subject.as_dict(),
        bins.table(),
        frame_rows.table(),
        files,
        source_hash(files),
        dict(parameters or {}),
    )
