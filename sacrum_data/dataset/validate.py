"""Validation of a grid dataset on disk: schemas, shapes, table consistency and every hash.

Every check runs and every problem is collected, so that one report lists all that is wrong.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa

from sacrum_data.dataset.hashing import (
    MANIFEST_CHECKSUM_KEY,
    dump_manifest,
    file_problem,
    hash_content,
    hash_manifest,
)
from sacrum_data.dataset.reader import GridShape, find_leftovers, read_npz_info
from sacrum_data.dataset.schema import (
    FRAMES_ARRAY,
    MANIFEST_NAME,
    TABLES,
    Split,
    TableName,
    check_format_version,
    is_valid_subject_id,
    npz_relpath,
)
from sacrum_data.dataset.schema_files import read_manifest_schema, read_table_schema_file
from sacrum_data.dataset.tables import read_table_file, schema_problems, upgrade_table
from sacrum_data.errors import DatasetFormatError

_MAX_MESSAGE = 300


@dataclass(frozen=True)
class Problem:
    """One thing wrong with a dataset: the file (relative to the dataset folder) and what is wrong."""

    file: str
    message: str

    def __str__(self) -> str:
        return f"{self.file}: {self.message}"


def validate_dataset(path: Path | str) -> list[Problem]:
    """Check a dataset folder completely; an empty list means it is valid.

    Checks dataset.json against the JSON Schema (and its own checksum), every table against its Arrow
    schema, the tables against each other and the manifest, every npz's shape and dtype, every file's
    size and sha256, the content hash, and files that are missing or unexpected.
    """
    root = Path(path)
    if not (root / MANIFEST_NAME).is_file():
        return [Problem(MANIFEST_NAME, _no_manifest_message(root))]
    problems: list[Problem] = []
    manifest = _check_manifest(root, problems)
    if manifest is None:
        return problems
    _check_files(root, manifest, problems)
    tables = _check_table_files(root, int(manifest["format_version"]), problems)
    grid = _grid_shape(manifest)
    subject_ids = _subject_ids(manifest)
    if grid is not None:
        problems += find_table_problems(tables, grid, subject_ids)
        _check_frames(root, manifest, grid, problems)
    _check_provenance(manifest, tables, problems)
    return problems


def _no_manifest_message(root: Path) -> str:
    if root.is_dir():
        return f"'{root}' is not a sacrum-nav grid dataset: it has no {MANIFEST_NAME}."
    old, _ = find_leftovers(root)
    if old:
        return f"No dataset at '{root}': a write was interrupted; the previous version is in '{old[-1]}'."
    return f"No dataset at '{root}': the folder does not exist."


def _clip(text: str) -> str:
    return text if len(text) <= _MAX_MESSAGE else text[: _MAX_MESSAGE - 3] + "..."


def _check_manifest(root: Path, problems: list[Problem]) -> dict[str, Any] | None:
    """Parse dataset.json and check it; None when it cannot be used for the other checks."""
    path = root / MANIFEST_NAME
    try:
        text = path.read_text(encoding="utf-8")
        manifest = json.loads(text)
    except (OSError, ValueError) as exc:
        problems.append(Problem(MANIFEST_NAME, f"cannot be read as JSON: {exc}"))
        return None
    if not isinstance(manifest, dict):
        problems.append(Problem(MANIFEST_NAME, "is not a JSON object"))
        return None
    try:
        check_format_version(path, manifest)
    except DatasetFormatError as exc:
        problems.append(Problem(MANIFEST_NAME, str(exc)))
        return None
    import jsonschema  # here, not on top: 0.1-0.2 s of every command's start, ingest's too

    validator = jsonschema.Draft202012Validator(read_manifest_schema())
    for error in sorted(validator.iter_errors(manifest), key=lambda e: [str(p) for p in e.absolute_path]):
        where = "/".join(str(p) for p in error.absolute_path) or "(top level)"
        problems.append(Problem(MANIFEST_NAME, _clip(f"{where}: {error.message}")))
    try:
        if manifest.get(MANIFEST_CHECKSUM_KEY) != hash_manifest(manifest):
            problems.append(
                Problem(
                    MANIFEST_NAME,
                    f"its content differs from its {MANIFEST_CHECKSUM_KEY}: edited or corrupted",
                )
            )
        if text != dump_manifest(manifest):
            problems.append(
                Problem(MANIFEST_NAME, "is not laid out as the writer writes it: edited or corrupted")
            )
    except ValueError as exc:
        problems.append(Problem(MANIFEST_NAME, f"holds a value JSON cannot represent: {exc}"))
    return manifest


def _subject_ids(manifest: Mapping[str, Any]) -> list[str]:
    """The subject ids the manifest lists that can name a file (the JSON Schema reports the others)."""
    subjects = manifest.get("subjects")
    if not isinstance(subjects, list):
        return []
    return [s for s in subjects if isinstance(s, str) and is_valid_subject_id(s)]


def _grid_shape(manifest: Mapping[str, Any]) -> GridShape | None:
    grid, frame = manifest.get("grid"), manifest.get("frame")
    if not (isinstance(grid, dict) and isinstance(frame, dict)):
        return None
    values = [grid.get(n) for n in GridShape._fields] + [frame.get("height"), frame.get("width")]
    if not all(isinstance(v, int) and v > 0 for v in values):
        return None
    return GridShape(grid["rows"], grid["cols"], grid["frames_per_bin"])


def _files_on_disk(root: Path) -> set[str]:
    return {
        p.relative_to(root).as_posix()
        for p in root.rglob("*")
        if (p.is_file() or p.is_symlink()) and p.relative_to(root).as_posix() != MANIFEST_NAME
    }


def _listed_files(manifest: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
    files = manifest.get("files")
    if not isinstance(files, dict):
        return {}
    return {k: v for k, v in files.items() if isinstance(v, dict)}


def _check_files(root: Path, manifest: Mapping[str, Any], problems: list[Problem]) -> None:
    """Every listed file against the disk (size, sha256), the unlisted ones, and the content hash."""
    listed = _listed_files(manifest)
    on_disk = _files_on_disk(root)
    subjects = _subject_ids(manifest)
    expected = {t.file for t in TableName} | {npz_relpath(s) for s in subjects}
    for relpath in sorted(expected - set(listed)):
        problems.append(Problem(relpath, "is part of the dataset but not listed in dataset.json 'files'"))
    for relpath in sorted(set(listed) - expected):
        problems.append(
            Problem(relpath, "is listed in dataset.json 'files' but belongs to no table or subject")
        )
    for relpath, entry in sorted(listed.items()):
        if relpath not in on_disk:
            problems.append(Problem(relpath, "is missing: listed in dataset.json but not on disk"))
            continue
        try:
            problem = file_problem(root / relpath, entry)
        except OSError as exc:
            problem = f"cannot be read: {exc.strerror or exc}"
        if problem is not None:
            problems.append(Problem(relpath, problem))
    for relpath in sorted(on_disk - set(listed)):
        problems.append(Problem(relpath, "is unexpected: not listed in dataset.json; remove it"))
    hashes = {k: str(v.get("sha256")) for k, v in listed.items()}
    if manifest.get("dataset_version") != hash_content(hashes):
        problems.append(
            Problem(MANIFEST_NAME, "dataset_version is not the content hash of the files it lists")
        )
    history = manifest.get("history")
    last = history[-1] if isinstance(history, list) and history else None
    if isinstance(last, dict) and last.get("version") != manifest.get("dataset_version"):
        problems.append(Problem(MANIFEST_NAME, "the last history entry's version is not dataset_version"))


def _check_table_files(root: Path, format_version: int, problems: list[Problem]) -> dict[TableName, pa.Table]:
    """Read each table and check it against its schema file as of the dataset's format version; returns
    the tables that could be read, as the current version has them (older ones: `upgrade_table`)."""
    tables: dict[TableName, pa.Table] = {}
    for name in TableName:
        path = root / name.file
        if not path.is_file():
            continue
        try:
            table = read_table_file(path)
        except (pa.ArrowException, OSError, ValueError) as exc:
            problems.append(Problem(name.file, _clip(f"cannot be read as Parquet: {exc}")))
            continue
        found = schema_problems(read_table_schema_file(name, format_version=format_version), table.schema)
        problems += [Problem(name.file, p) for p in found]
        if not found:
            tables[name] = upgrade_table(TABLES[name], table)
    return tables


def _row(frame: pd.DataFrame, key: Sequence[str]) -> str:
    first = frame.iloc[0]
    return ", ".join(f"{name}={first[name]}" for name in key)


def _key_problems(
    name: TableName, frame: pd.DataFrame, bounds: Mapping[str, int], subject_ids: Sequence[str]
) -> list[Problem]:
    file, key = name.file, ["subject_id", *bounds]
    problems = []
    found_ids = set(frame["subject_id"])
    for sid in sorted(set(subject_ids) - found_ids):
        problems.append(Problem(file, f"has no rows for subject '{sid}'"))
    for sid in sorted(found_ids - set(subject_ids)):
        problems.append(Problem(file, f"has rows for subject '{sid}', which dataset.json does not list"))
    for column, bound in bounds.items():
        outside = frame[(frame[column] < 0) | (frame[column] >= bound)]
        if len(outside):
            problems.append(
                Problem(
                    file,
                    f"{len(outside)} row(s) have {column} outside 0..{bound - 1}, e.g. {_row(outside, key)}",
                )
            )
    duplicated = frame[frame.duplicated(key)]
    if len(duplicated):
        problems.append(
            Problem(file, f"{len(duplicated)} duplicate {tuple(key)}, e.g. {_row(duplicated, key)}")
        )
    expected = math.prod(bounds.values())
    for subject, count in frame.groupby("subject_id").size().items():
        if count != expected and subject in subject_ids:
            problems.append(
                Problem(
                    file, f"subject '{subject}' has {count} rows, expected {expected} ({' x '.join(bounds)})"
                )
            )
    return problems


def find_table_problems(
    tables: Mapping[TableName, pa.Table], grid: GridShape, subject_ids: Sequence[str]
) -> list[Problem]:
    """Consistency of the tables with the grid and the subject list: complete, unique, in range.

    Args:
        tables: the tables to check (any that are absent are skipped).
        grid: the dataset's grid.
        subject_ids: the subjects dataset.json lists.
    """
    problems: list[Problem] = []
    bounds: dict[TableName, dict[str, int]] = {
        TableName.SUBJECTS: {},
        TableName.BINS: {"row": grid.rows, "col": grid.cols},
        TableName.FRAMES: {"row": grid.rows, "col": grid.cols, "slot": grid.frames_per_bin},
    }
    for name, table in tables.items():
        columns = ["subject_id", *bounds[name]]
        frame = table.select(columns).to_pandas()
        problems += _key_problems(name, frame, bounds[name], subject_ids)
        for field in TABLES[name].fields:
            if not field.nullable and table.column(field.name).null_count:
                problems.append(Problem(name.file, f"column '{field.name}' holds nulls"))
    subjects = tables.get(TableName.SUBJECTS)
    if subjects is not None:
        allowed = {s.value for s in Split}
        bad = sorted({s for s in subjects.column("split").to_pylist() if s is not None and s not in allowed})
        if bad:
            problems.append(
                Problem(TableName.SUBJECTS.file, f"split values {bad} are not one of {sorted(allowed)}")
            )
    return problems


def _check_frames(root: Path, manifest: Mapping[str, Any], grid: GridShape, problems: list[Problem]) -> None:
    frame = manifest["frame"]
    expected = (*grid, frame["height"], frame["width"])
    for sid in _subject_ids(manifest):
        relpath = npz_relpath(str(sid))
        if not (root / relpath).is_file():
            continue
        try:
            info = read_npz_info(root / relpath)
        except DatasetFormatError as exc:
            problems.append(Problem(relpath, _clip(str(exc))))
            continue
        if info.members != (f"{FRAMES_ARRAY}.npy",):
            problems.append(
                Problem(relpath, f"holds arrays {list(info.members)}, expected only '{FRAMES_ARRAY}'")
            )
        if info.dtype != np.uint8 or info.shape != expected:
            problems.append(Problem(relpath, f"holds {info.dtype} {info.shape}, expected uint8 {expected}"))
        if info.data_offset is None or info.fortran_order:
            problems.append(Problem(relpath, "is compressed or Fortran-ordered: it cannot be memory-mapped"))


def _check_provenance(
    manifest: Mapping[str, Any], tables: Mapping[TableName, pa.Table], problems: list[Problem]
) -> None:
    provenance = manifest.get("provenance")
    subjects = manifest.get("subjects")
    if not isinstance(provenance, dict) or not isinstance(subjects, list):
        return
    if not all(isinstance(s, str) for s in subjects):
        return  # the JSON Schema reports these
    if sorted(provenance) != sorted(subjects):
        problems.append(Problem(MANIFEST_NAME, "provenance does not name exactly the subjects it lists"))
    if subjects != sorted(subjects):
        problems.append(Problem(MANIFEST_NAME, "subjects are not sorted"))
    table = tables.get(TableName.SUBJECTS)
    if table is None:
        return
    for sid, source_hash in zip(
        table.column("subject_id").to_pylist(), table.column("source_hash").to_pylist(), strict=True
    ):
        entry = provenance.get(sid)
        if isinstance(entry, dict) and entry.get("source_hash") != source_hash:
            problems.append(
                Problem(
                    TableName.SUBJECTS.file, f"source_hash of '{sid}' differs from dataset.json provenance"
                )
            )
