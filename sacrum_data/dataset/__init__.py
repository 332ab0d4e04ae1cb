"""The grid dataset, format version 2: writing (atomic, incremental), reading (also version 1), validating
and migrating it."""

from sacrum_data.dataset.commit import killed_staging
from sacrum_data.dataset.hashing import hash_file
from sacrum_data.dataset.migrate import MigrationResult, migrate_dataset
from sacrum_data.dataset.reader import (
    Dataset,
    FrameShape,
    GridShape,
    HistoryEntry,
    NpzArrayInfo,
    open_dataset,
    read_npz_info,
)
from sacrum_data.dataset.rows import (
    BinRows,
    FrameRows,
    SourceFile,
    SubjectGrid,
    SubjectRow,
    source_files,
    source_hash,
    subject_grid,
)
from sacrum_data.dataset.schema import (
    FORMAT_NAME,
    FORMAT_VERSION,
    LABEL_COLUMNS,
    TABLES,
    HistoryAction,
    Split,
    TableName,
)
from sacrum_data.dataset.staged import StagedSubject, stage_subject
from sacrum_data.dataset.validate import Problem, validate_dataset
from sacrum_data.dataset.writer import (
    DatasetInfo,
    SubjectsWrite,
    existing_source_hashes,
    subjects_write,
    update_tables,
    write_subjects,
)
from sacrum_data.errors import StaleVersionError

__all__ = [
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "LABEL_COLUMNS",
    "TABLES",
    "BinRows",
    "Dataset",
    "DatasetInfo",
    "FrameRows",
    "FrameShape",
    "GridShape",
    "HistoryAction",
    "HistoryEntry",
    "MigrationResult",
    "NpzArrayInfo",
    "Problem",
    "SourceFile",
    "Split",
    "StagedSubject",
    "StaleVersionError",
    "SubjectGrid",
    "SubjectRow",
    "SubjectsWrite",
    "TableName",
    "existing_source_hashes",
    "hash_file",
    "killed_staging",
    "migrate_dataset",
    "open_dataset",
    "read_npz_info",
    "source_files",
    "source_hash",
    "stage_subject",
    "subject_grid",
    "subjects_write",
    "update_tables",
    "validate_dataset",
    "write_subjects",
]
