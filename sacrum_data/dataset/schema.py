"""The grid dataset format, version 1: its names, its three tables and the schema files that publish them.

The Arrow schemas are defined here, in code, so that reading and writing need no files beside the
package; `schemas/*.arrow.json` publish the same schemas for other tools, and a test checks that both
agree. `schemas/dataset.schema.json` (JSON Schema 2020-12) describes `dataset.json`.
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from typing import Any

import pyarrow as pa

from sacrum_data.errors import DatasetFormatError, SacrumDataError

FORMAT_NAME = "sacrum-nav-grid"
FORMAT_VERSION = 1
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


_UTC_US = pa.timestamp("us", tz="UTC")
_SUBJECT_ID = FieldSpec("subject_id", pa.string(), False, "Subject (volunteer session) id.")
_ROW = FieldSpec("row", pa.int16(), False, "Sweep index in acquisition order, 0..rows-1.")
_COL = FieldSpec(
    "col", pa.int16(), False, "Segment along the sweep, 0..cols-1; 0 where the first sweep starts."
)


def _f(name: str, type_: pa.DataType, description: str, *, nullable: bool = False) -> FieldSpec:
    return FieldSpec(name, type_, nullable, description)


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
        _f(
            "frames_per_bin_repeated", pa.int32(), "Bins with too few candidates, filled by repeating frames."
        ),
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
            "n_candidates", pa.int32(), "Posed frames that fell in the bin before frames_per_bin were chosen."
        ),
        _f("repeated", pa.bool_(), "True when the bin had fewer candidates than frames_per_bin (repeats)."),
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
    if version == FORMAT_VERSION:
        return
    if isinstance(version, int) and not isinstance(version, bool) and version > FORMAT_VERSION:
        raise DatasetFormatError(
            f"'{manifest_path}' is format version {version}; this sacrum-nav reads version "
            f"{FORMAT_VERSION}. Upgrade sacrum-nav (pip install -U sacrum-nav)."
        )
    raise DatasetFormatError(
        f"'{manifest_path}' is format version {version!r}; this sacrum-nav reads version {FORMAT_VERSION}. "
        f"Migrate it with: sacrum-data migrate {manifest_path.parent}"
    )


# --- Arrow type strings, as the schema files spell them -------------------------------------------

_SIMPLE_TYPES: dict[str, pa.DataType] = {
    "int8": pa.int8(),
    "int16": pa.int16(),
    "int32": pa.int32(),
    "int64": pa.int64(),
    "float32": pa.float32(),
    "float64": pa.float64(),
    "bool": pa.bool_(),
    "string": pa.string(),
}
_TIMESTAMP_RE = re.compile(r"timestamp\[(s|ms|us|ns)(?:, *([A-Za-z_/+-]+))?\]")


def format_arrow_type(type_: pa.DataType) -> str:
    """The schema files' spelling of an Arrow type: 'int16', 'list<string>', 'timestamp[us, UTC]'."""
    for text, simple in _SIMPLE_TYPES.items():
        if type_ == simple:
            return text
    if pa.types.is_list(type_):
        return f"list<{format_arrow_type(type_.value_type)}>"
    if pa.types.is_timestamp(type_):
        return f"timestamp[{type_.unit}, {type_.tz}]" if type_.tz else f"timestamp[{type_.unit}]"
    raise ValueError(f"Arrow type {type_} has no spelling in the schema files")


def parse_arrow_type(text: str) -> pa.DataType:
    """The Arrow type a schema file's type string names (ValueError for one it cannot name)."""
    text = text.strip()
    if text in _SIMPLE_TYPES:
        return _SIMPLE_TYPES[text]
    if text.startswith("list<") and text.endswith(">"):
        return pa.list_(parse_arrow_type(text[5:-1]))
    match = _TIMESTAMP_RE.fullmatch(text)
    if match:
        return pa.timestamp(match.group(1), tz=match.group(2))
    raise ValueError(f"unknown Arrow type string {text!r}")


# --- The schema files -------------------------------------------------------------------------------


def describe_table(spec: TableSpec) -> dict[str, Any]:
    """The content of `schemas/<table>.arrow.json` for a table, as this code defines it."""
    return {
        "table": spec.name.value,
        "format_version": FORMAT_VERSION,
        "file": spec.name.file,
        "description": spec.description,
        "key": list(spec.key),
        "fields": [
            {
                "name": f.name,
                "type": format_arrow_type(f.type),
                "nullable": f.nullable,
                "description": f.description,
            }
            for f in spec.fields
        ],
    }


def find_schema_dir() -> Path:
    """The folder with the schema files: $SACRUM_NAV_SCHEMA_DIR, else the source tree's `schemas/`."""
    override = os.environ.get(SCHEMA_DIR_ENV)
    candidate = Path(override) if override else Path(__file__).resolve().parents[2] / "schemas"
    if not (candidate / "dataset.schema.json").is_file():
        raise SacrumDataError(
            f"The dataset schema files are not in '{candidate}'. Set {SCHEMA_DIR_ENV} to the folder "
            "that holds dataset.schema.json (the 'schemas' folder of the sacrum-nav source)."
        )
    return candidate


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise SacrumDataError(f"Cannot read schema file '{path}': {exc}") from exc


def read_manifest_schema(schema_dir: Path | None = None) -> dict[str, Any]:
    """The JSON Schema of dataset.json, from `schemas/dataset.schema.json`."""
    folder = schema_dir if schema_dir is not None else find_schema_dir()
    schema: dict[str, Any] = _read_json(folder / "dataset.schema.json")
    return schema


def read_table_schema_file(name: TableName, schema_dir: Path | None = None) -> pa.Schema:
    """The Arrow schema that `schemas/<name>.arrow.json` describes.

    Raises:
        SacrumDataError: the file is missing, is not JSON, or names an unknown type.
    """
    folder = schema_dir if schema_dir is not None else find_schema_dir()
    path = folder / f"{name.value}.arrow.json"
    content = _read_json(path)
    try:
        return pa.schema(
            [
                pa.field(f["name"], parse_arrow_type(f["type"]), nullable=f["nullable"])
                for f in content["fields"]
            ]
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise SacrumDataError(f"Schema file '{path}' is malformed: {exc!r}") from exc
