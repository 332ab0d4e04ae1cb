"""The grid dataset format, version 2 (reads 1): its names, its three tables and their columns.

The Arrow schemas are defined here, in code, so that reading and writing need no files beside the
package; `schemas/*.arrow.json` publish the same schemas for other tools (`schema_files.py`), and a
test checks that both agree. `schemas/dataset.schema.json` (JSON Schema 2020-12) describes `dataset.json`.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from typing import Any

import pyarrow as pa

from sacrum_data.errors import DatasetFormatError

FORMAT_NAME = "sacrum-nav-grid"
FORMAT_VERSION = 2
READABLE_FORMAT_VERSIONS = (1, 2)
"""Versions this code reads: a table of an older one lacks the columns added since, which read as the
value they stood for then (`FieldSpec.before`)."""
MANIFEST_NAME = "dataset.json"
FRAMES_DIR = "frames"
FRAMES_ARRAY = "frames"
"""The name of the one array in every `frames/<subject_id>.npz`."""
SUBJECT_ID_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$"
"""Subject ids name files (`frames/<id>.npz`), so they are kept to portable file-name characters."""
SCHEMA_DIR_ENV = "SACRUM_NAV_SCHEMA_DIR"
"""Environment variable naming the folder of schema files, where the source tree's `schemas/` is absent."""
STAGING_INFIX = ".staging-"
OLD_INFIX = ".old-"

CONVENTIONS: dict[str, str] = {
    "row": "Sweep index in acquisition order, 0 = the first sweep recorded.",
    "col": "Segment along the sweep, of equal length; col 0 = the end where the first sweep starts.",
    "slot": "Position in a bin's frame stack, 0..frames_per_bin-1; the frames nearest the bin centre.",
    "positions": "Millimetres in the recording's base frame (the robot base); quaternions are x, y, z, w.",
    "time": "Integer nanoseconds on the robot clock.",
    "frames": "frames/<subject_id>.npz holds uint8 'frames' [rows, cols, frames_per_bin, height, width].",
}


class TableName(StrEnum):
    """The Parquet tables of a grid dataset."""

    SUBJECTS = "subjects"
    BINS = "bins"
    FRAMES = "frames"

    @property
    def file(self) -> str:
        """The table's file name inside the dataset folder."""
        return f"{self.value}.parquet"


class Split(StrEnum):
    """The values of `subjects.split` (null while no split is made)."""

    TRAIN = "train"
    VAL = "val"
    TEST = "test"


class HistoryAction(StrEnum):
    """The actions the tools record in `dataset.json` history; other tools may add their own names."""

    INGEST = "ingest"
    LABEL = "label"
    SPLIT = "split"
    IMPORT_LEGACY = "import-legacy"
    MIGRATE = "migrate"


@dataclass(frozen=True)
class FieldSpec:
    """One column of a table."""

    name: str
    type: pa.DataType
    nullable: bool
    description: str
    added_in: int = 1
    """The format version that added the column."""
    before: Any = None
    """The value the column stands for in datasets of older versions (which do not have it)."""

    def to_arrow(self) -> pa.Field:
        """The Arrow field of this column."""
        return pa.field(self.name, self.type, nullable=self.nullable)


@dataclass(frozen=True)
class TableSpec:
    """One table: its columns in file order, its key and the columns `update_tables` may change."""

    name: TableName
    description: str
    key: tuple[str, ...]
    fields: tuple[FieldSpec, ...]
    editable: tuple[str, ...] = ()

    @property
    def schema(self) -> pa.Schema:
        """The Arrow schema every file of this table has."""
        return pa.schema([f.to_arrow() for f in self.fields])

    @property
    def names(self) -> tuple[str, ...]:
        """The column names in file order."""
        return tuple(f.name for f in self.fields)

    def field(self, name: str) -> FieldSpec:
        """The column called `name` (KeyError when there is none)."""
        for spec in self.fields:
            if spec.name == name:
                return spec
        raise KeyError(name)

    def as_of(self, format_version: int) -> TableSpec:
        """The table as datasets of an older format version have it: without the columns added since."""
        kept = tuple(f for f in self.fields if f.added_in <= format_version)
        return TableSpec(self.name, self.description, self.key, kept, self.editable)


_UTC_US = pa.timestamp("us", tz="UTC")
_SUBJECT_ID = FieldSpec("subject_id", pa.string(), False, "Subject (volunteer session) id.")
_ROW = FieldSpec("row", pa.int16(), False, "Sweep index in acquisition order, 0..rows-1.")
_COL = FieldSpec(
    "col", pa.int16(), False, "Segment along the sweep, 0..cols-1; 0 where the first sweep starts."
)


def _f(
    name: str,
    type_: pa.DataType,
    description: str,
    *,
    nullable: bool = False,
    added_in: int = 1,
    before: Any = None,
) -> FieldSpec:
    return FieldSpec(name, type_, nullable, description, added_in, before)


SUBJECTS = TableSpec(
    TableName.SUBJECTS,
    "One row per subject: where its grid came from, how it was built, and its split.",
    key=("subject_id",),
    editable=("split",),
    fields=(
        _f("subject_id", pa.string(), "Subject id; the raw folder name. Names frames/<subject_id>.npz."),
        _f("split", pa.string(), "train, val or test; null while no split is made.", nullable=True),
        _f(
            "source", pa.string(), "Where the grid came from: the raw folder name, or 'legacy' for an import."
        ),
        _f(
            "source_hash", pa.string(), "sha256 over the subject's source files (provenance in dataset.json)."
        ),
        _f("n_video_frames", pa.int64(), "Frames in the source video."),
        _f(
            "n_posed_frames",
            pa.int64(),
            "Video frames that got a robot pose (interpolated at the frame time).",
        ),
        _f("n_dropped_no_pose", pa.int64(), "Video frames dropped because no pose was within tolerance."),
        _f("n_sweeps", pa.int32(), "Sweeps found in the trajectory."),
        _f("frames_per_bin_repeated", pa.int32(), "Bins holding a frame more than once (--allow-repeat)."),
        _f("sync_method", pa.string(), "How video and robot clocks were aligned (e.g. timestamps, motion)."),
        _f(
            "sync_offset_ns",
            pa.int64(),
            "Robot-clock minus presentation time of the first frame in the first sweep, ns; null if none.",
            nullable=True,
        ),
        _f("sync_residual_ms", pa.float64(), "Residual of the clock alignment, ms.", nullable=True),
        _f("sync_confidence", pa.float64(), "Confidence of the clock alignment, 0..1.", nullable=True),
        _f("crop", pa.list_(pa.int32()), "Ultrasound region in the capture: x, y, w, h (px).", nullable=True),
        _f("flags", pa.list_(pa.string()), "Warnings raised while building this subject; empty when none."),
        _f("ingested_at", _UTC_US, "When the subject's grid was built (UTC)."),
    ),
)

BINS = TableSpec(
    TableName.BINS,
    "One row per (subject, row, col): the bin's centre and its label.",
    key=("subject_id", "row", "col"),
    editable=("is_sacrum", "label_source", "label_annotator", "labelled_at"),
    fields=(
        _SUBJECT_ID,
        _ROW,
        _COL,
        _f("center_x_mm", pa.float64(), "Bin centre x, mm, in the recording's base frame."),
        _f("center_y_mm", pa.float64(), "Bin centre y, mm, in the recording's base frame."),
        _f("center_z_mm", pa.float64(), "Bin centre z, mm, in the recording's base frame."),
        _f(
            "n_candidates",
            pa.int32(),
            "Distinct posed frames that fell in the bin; with fewer than frames_per_bin it took frames "
            "from past its edges (frames_outside) or repeated them.",
        ),
        _f("repeated", pa.bool_(), "True when the bin holds a frame more than once (--allow-repeat)."),
        _f(
            "frames_outside",
            pa.int32(),
            "Stored frames of the bin that lie past its edges (placed in a neighbouring bin of the "
            "sweep), taken because it had fewer distinct frames than frames_per_bin; 0 when none.",
            added_in=2,
            before=0,
        ),
        _f(
            "outside_mm",
            pa.float64(),
            "How far the furthest of them lies past the bin's edge, mm along the sweep; 0.0 when none.",
            added_in=2,
            before=0.0,
        ),
        _f(
            "is_sacrum",
            pa.bool_(),
            "True when the bin shows the sacrum (a goal); null = unlabelled.",
            nullable=True,
        ),
        _f(
            "label_source",
            pa.string(),
            "Where the label came from: manual, csv, truth, legacy, ...",
            nullable=True,
        ),
        _f("label_annotator", pa.string(), "Who labelled the bin.", nullable=True),
        _f("labelled_at", _UTC_US, "When the bin was labelled (UTC).", nullable=True),
    ),
)

FRAMES = TableSpec(
    TableName.FRAMES,
    "One row per stored frame: where and when it was taken; (row, col, slot) index its npz array.",
    key=("subject_id", "row", "col", "slot"),
    fields=(
        _SUBJECT_ID,
        _ROW,
        _COL,
        _f("slot", pa.int8(), "Position in the bin's frame stack, 0..frames_per_bin-1."),
        _f("source_frame_index", pa.int64(), "0-based index of the frame in the source video."),
        _f("timestamp_ns", pa.int64(), "Frame time on the robot clock, ns."),
        _f("x_mm", pa.float64(), "Probe position x at the frame time, mm, base frame."),
        _f("y_mm", pa.float64(), "Probe position y at the frame time, mm, base frame."),
        _f("z_mm", pa.float64(), "Probe position z at the frame time, mm, base frame."),
        _f("qx", pa.float64(), "Probe orientation, unit quaternion x."),
        _f("qy", pa.float64(), "Probe orientation, unit quaternion y."),
        _f("qz", pa.float64(), "Probe orientation, unit quaternion z."),
        _f("qw", pa.float64(), "Probe orientation, unit quaternion w."),
        _f("sweep_index", pa.int16(), "Sweep (acquisition order) the frame was taken from."),
        _f("along_sweep_mm", pa.float64(), "Distance along the sweep from its start, mm."),
        _f(
            "distance_to_center_mm", pa.float64(), "Distance from the frame's position to the bin centre, mm."
        ),
    ),
)

TABLES: dict[TableName, TableSpec] = {t.name: t for t in (SUBJECTS, BINS, FRAMES)}
LABEL_COLUMNS = BINS.editable


def tables_changed_since(format_version: int) -> tuple[TableName, ...]:
    """The tables whose columns differ between `format_version` and this one: a write of a dataset in
    that version rewrites them (the others' files stay as they are)."""
    return tuple(name for name, spec in TABLES.items() if spec.as_of(format_version).fields != spec.fields)


def npz_relpath(subject_id: str) -> str:
    """The relative path of a subject's frames inside the dataset folder."""
    return f"{FRAMES_DIR}/{subject_id}.npz"


def is_valid_subject_id(subject_id: str) -> bool:
    """Whether `subject_id` can name a file in every dataset (see SUBJECT_ID_PATTERN)."""
    return re.fullmatch(SUBJECT_ID_PATTERN, subject_id) is not None


def check_format_version(manifest_path: Path, manifest: dict[str, Any]) -> None:
    """Raise DatasetFormatError unless the manifest names this format and version, saying what to do.

    Args:
        manifest_path: the dataset.json the manifest came from (named in the message).
        manifest: its parsed content.
    """
    if manifest.get("format") != FORMAT_NAME:
        raise DatasetFormatError(
            f"'{manifest_path}' is not a sacrum-nav grid dataset: format is {manifest.get('format')!r}, "
            f"expected {FORMAT_NAME!r}."
        )
    version = manifest.get("format_version")
    number = version if isinstance(version, int) and not isinstance(version, bool) else None
    if number in READABLE_FORMAT_VERSIONS:
        return
    readable = f"versions {READABLE_FORMAT_VERSIONS[0]} to {FORMAT_VERSION}"
    if number is not None and number > FORMAT_VERSION:
        raise DatasetFormatError(
            f"'{manifest_path}' is format version {version}; this sacrum-nav reads {readable}. "
            "Upgrade sacrum-nav (pip install -U sacrum-nav)."
        )
    raise DatasetFormatError(
        f"'{manifest_path}' is format version {version!r}; this sacrum-nav reads {readable}. "
        f"Migrate it with: sacrum-data migrate {manifest_path.parent}"
    )
