"""Reading a grid dataset: its manifest, its tables (lazily) and each subject's frames (memory-mapped)."""

from __future__ import annotations

import functools
import glob
import json
import logging
import math
import struct
import tokenize
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt
import pandas as pd
import pyarrow as pa

from sacrum_data.dataset.hashing import MANIFEST_CHECKSUM_KEY, FileChecker, hash_manifest
from sacrum_data.dataset.schema import (
    FRAMES_ARRAY,
    MANIFEST_NAME,
    OLD_INFIX,
    STAGING_INFIX,
    TABLES,
    TableName,
    TableSpec,
    check_format_version,
    npz_relpath,
)
from sacrum_data.dataset.tables import read_parquet
from sacrum_data.errors import DatasetFormatError, SacrumDataError

logger = logging.getLogger(__name__)

_LOCAL_HEADER = struct.Struct("<4s5H3L2H")
_DAMAGED_NPZ_ERRORS = (
    # What zipfile and numpy's .npy header parser raise for damaged bytes (found by fuzzing).
    zipfile.BadZipFile,
    zipfile.LargeZipFile,
    NotImplementedError,  # a damaged compression-method field
    OSError,
    ValueError,
    TypeError,
    SyntaxError,
    EOFError,
    struct.error,
    tokenize.TokenError,
)
_MASKED_DTYPES: dict[pa.DataType, Any] = {
    pa.bool_(): pd.BooleanDtype(),
    pa.int8(): pd.Int8Dtype(),
    pa.int16(): pd.Int16Dtype(),
    pa.int32(): pd.Int32Dtype(),
    pa.int64(): pd.Int64Dtype(),
}


class GridShape(NamedTuple):
    """The grid every subject of a dataset has."""

    rows: int
    cols: int
    frames_per_bin: int


class FrameShape(NamedTuple):
    """The stored size of every frame, pixels."""

    height: int
    width: int


@dataclass(frozen=True)
class HistoryEntry:
    """One write in a dataset's history."""

    version: str
    parent_version: str | None
    action: str
    when: str
    tool_version: str
    parameters: dict[str, Any]
    subjects: tuple[str, ...]
    summary: str


@dataclass(frozen=True)
class NpzArrayInfo:
    """Where and what the frames array of an .npz file is, read from its headers alone."""

    members: tuple[str, ...]
    shape: tuple[int, ...]
    dtype: np.dtype[Any]
    fortran_order: bool
    data_offset: int | None
    """Byte offset of the array data in the file; None when the member is compressed (no mmap)."""


def _history_entry(entry: dict[str, Any]) -> HistoryEntry:
    parent = entry.get("parent_version")
    parameters = entry.get("parameters")
    return HistoryEntry(
        version=str(entry.get("version", "")),
        parent_version=None if parent is None else str(parent),
        action=str(entry.get("action", "")),
        when=str(entry.get("when", "")),
        tool_version=str(entry.get("tool_version", "")),
        parameters=parameters if isinstance(parameters, dict) else {},
        subjects=tuple(str(s) for s in entry.get("subjects") or ()),
        summary=str(entry.get("summary", "")),
    )


def find_leftovers(root: Path) -> tuple[list[Path], list[Path]]:
    """Folders beside `root` left by interrupted writes: (previous versions, staging folders), by age."""
    name = glob.escape(root.name)
    old = sorted(root.parent.glob(f"{name}{OLD_INFIX}*"))
    staging = sorted(root.parent.glob(f".{name}{STAGING_INFIX}*"))
    return old, staging


def _missing_dataset_error(root: Path) -> DatasetFormatError:
    old, staging = find_leftovers(root)
    if not old:
        extra = (
            f" Incomplete staging folders from an interrupted write can be deleted: {staging}."
            if staging
            else ""
        )
        return DatasetFormatError(f"No dataset at '{root}': the folder does not exist.{extra}")
    complete = [s for s in staging if (s / MANIFEST_NAME).is_file()]
    newer = f" The new version, complete, is in '{complete[-1]}'." if complete else ""
    return DatasetFormatError(
        f"No dataset at '{root}': a write was interrupted while it swapped versions. The previous version "
        f"is in '{old[-1]}'.{newer} Restore it with: mv '{old[-1]}' '{root}'"
    )


def read_manifest(root: Path) -> dict[str, Any]:
    """The parsed dataset.json of a dataset folder, after checking the format and its version.

    Raises:
        DatasetFormatError: no dataset there (saying what to do after an interrupted write), unreadable
            JSON, another format or format version (with the command that migrates).
    """
    root = Path(root)
    if not root.exists():
        raise _missing_dataset_error(root)
    path = root / MANIFEST_NAME
    if not path.is_file():
        raise DatasetFormatError(f"'{root}' is not a sacrum-nav grid dataset: it has no {MANIFEST_NAME}.")
    try:
        manifest = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise DatasetFormatError(f"Cannot read '{path}': {exc}. Run: sacrum-data validate {root}") from exc
    if not isinstance(manifest, dict):
        raise DatasetFormatError(f"'{path}' is not a JSON object. Run: sacrum-data validate {root}")
    check_format_version(path, manifest)
    _check_manifest_shape(path, manifest)
    old, _ = find_leftovers(root)
    for folder in old:
        logger.warning("'%s' is left from an interrupted write; '%s' is complete: delete it.", folder, root)
    return manifest


def _check_manifest_shape(path: Path, manifest: dict[str, Any]) -> None:
    """The few checks a reader needs; `validate_dataset` checks everything against the JSON Schema."""
    problems = []
    for key, kind in (("dataset_version", str), ("grid", dict), ("frame", dict), ("subjects", list)):
        if not isinstance(manifest.get(key), kind):
            problems.append(f"'{key}' is missing or not a {kind.__name__}")
    for key, names in (("grid", GridShape._fields), ("frame", FrameShape._fields)):
        section = manifest.get(key)
        if isinstance(section, dict):
            problems += [
                f"'{key}.{n}' is not an integer" for n in names if not isinstance(section.get(n), int)
            ]
    if problems:
        raise DatasetFormatError(
            f"'{path}' is malformed: {'; '.join(problems)}. Run: sacrum-data validate {path.parent}"
        )
    if manifest.get(MANIFEST_CHECKSUM_KEY) != hash_manifest(manifest):
        logger.warning(
            "'%s' was edited after it was written (its checksum differs); run sacrum-data validate.", path
        )


def read_npz_info(path: Path) -> NpzArrayInfo:
    """Shape, dtype and data offset of the frames array in an .npz, from its headers (data not read).

    Raises:
        DatasetFormatError: not a zip, no frames array, or an unreadable .npy header (names the file).
    """
    member = f"{FRAMES_ARRAY}.npy"
    try:
        with zipfile.ZipFile(path) as archive:
            members = tuple(archive.namelist())
            info = archive.getinfo(member)
            if info.compress_type != zipfile.ZIP_STORED:
                with archive.open(member) as stream:
                    shape, fortran, dtype = _read_npy_header(stream)
                return NpzArrayInfo(members, shape, dtype, fortran, None)
        with open(path, "rb") as raw:
            raw.seek(info.header_offset)
            magic, *_, name_len, extra_len = _LOCAL_HEADER.unpack(raw.read(_LOCAL_HEADER.size))
            if magic != b"PK\x03\x04":
                raise ValueError("bad local zip header")
            raw.seek(info.header_offset + _LOCAL_HEADER.size + name_len + extra_len)
            shape, fortran, dtype = _read_npy_header(raw)
            return NpzArrayInfo(members, shape, dtype, fortran, raw.tell())
    except KeyError as exc:
        raise DatasetFormatError(f"'{path}' has no '{FRAMES_ARRAY}' array") from exc
    except _DAMAGED_NPZ_ERRORS as exc:
        raise DatasetFormatError(f"Cannot read '{path}' as an .npz file: {exc}") from exc


def _read_npy_header(stream: Any) -> tuple[tuple[int, ...], bool, np.dtype[Any]]:
    version = np.lib.format.read_magic(stream)
    if version == (1, 0):
        return np.lib.format.read_array_header_1_0(stream)
    if version == (2, 0):
        return np.lib.format.read_array_header_2_0(stream)
    raise ValueError(f"unsupported .npy version {version}")


def open_dataset(path: Path | str, verify: bool = True) -> Dataset:
    """Open a grid dataset folder; tables and frames are read when first used.

    Args:
        path: the dataset folder.
        verify: check the tables' sha256 against dataset.json now, and each subject's frames file when
            it is first loaded (`Dataset.load_frames`); False reads whatever is on disk.

    Raises:
        DatasetFormatError: see `read_manifest`; with `verify`, a table that differs from dataset.json.
    """
    root = Path(path)
    dataset = Dataset(root, read_manifest(root), verify=verify)
    if verify:
        for name in TableName:
            dataset.check_file(name.file)
    return dataset


class Dataset:
    """An open grid dataset, of this format version or an older one read as this one. Tables load on first
    access, frames per subject; with `verify`, each file is checked against dataset.json before first use."""

    def __init__(self, root: Path, manifest: dict[str, Any], *, verify: bool = True) -> None:
        """Wrap a manifest that `read_manifest` checked; use `open_dataset` rather than this."""
        self._root, self._manifest = root, manifest
        self._tables: dict[TableName, pa.Table] = {}
        files = manifest.get("files")
        self._checker = FileChecker(root, files if isinstance(files, dict) else {}) if verify else None

    def __repr__(self) -> str:
        return f"Dataset('{self._root}', version={self.version[:12]}, subjects={len(self.subject_ids)})"

    @property
    def root(self) -> Path:
        """The dataset folder."""
        return self._root

    @property
    def manifest(self) -> dict[str, Any]:
        """The parsed dataset.json (treat as read-only)."""
        return self._manifest

    @property
    def version(self) -> str:
        """The content hash of this version (sha256 hex)."""
        return str(self._manifest["dataset_version"])

    @property
    def format_version(self) -> int:
        """The format version of the files on disk (FORMAT_VERSION, or an older one this code reads)."""
        return int(self._manifest["format_version"])

    @property
    def subject_ids(self) -> tuple[str, ...]:
        """The subjects, sorted."""
        return tuple(self._manifest["subjects"])

    @property
    def grid_shape(self) -> GridShape:
        """(rows, cols, frames_per_bin)."""
        grid = self._manifest["grid"]
        return GridShape(grid["rows"], grid["cols"], grid["frames_per_bin"])

    @property
    def frame_shape(self) -> FrameShape:
        """(height, width) of every stored frame."""
        frame = self._manifest["frame"]
        return FrameShape(frame["height"], frame["width"])

    @property
    def history(self) -> tuple[HistoryEntry, ...]:
        """Every write that made this version, oldest first."""
        entries = self._manifest.get("history")
        return (
            tuple(_history_entry(e) for e in entries if isinstance(e, dict))
            if isinstance(entries, list)
            else ()
        )

    def source_hashes(self) -> dict[str, str]:
        """subject id -> source hash, from the provenance in dataset.json."""
        provenance = self._manifest.get("provenance", {})
        return {sid: str(provenance[sid]["source_hash"]) for sid in self.subject_ids if sid in provenance}

    def check_file(self, relpath: str) -> None:
        """With `verify`, refuse a file whose size or sha256 is not what dataset.json lists; each file is
        hashed once (again only if it was replaced on disk since). Without `verify`, nothing.

        Raises:
            DatasetFormatError: the file differs or cannot be read (names it; says to run validate).
        """
        if self._checker is not None:
            self._checker.check(relpath)

    def arrow_table(self, name: TableName | str) -> pa.Table:
        """One table as Arrow, read on first use.

        Raises:
            DatasetFormatError: the file is unreadable, differs from dataset.json, or has another schema.
        """
        table_name = TableName(name)
        if table_name not in self._tables:
            self.check_file(table_name.file)
            path, spec = self._root / table_name.file, TABLES[table_name]
            self._tables[table_name] = read_parquet(path, spec, format_version=self.format_version)
        return self._tables[table_name]

    @functools.cached_property
    def subjects(self) -> pd.DataFrame:
        """subjects.parquet as pandas (nullable ints and bools as pandas masked dtypes)."""
        return table_to_pandas(self.arrow_table(TableName.SUBJECTS), TABLES[TableName.SUBJECTS])

    @functools.cached_property
    def bins(self) -> pd.DataFrame:
        """bins.parquet as pandas; is_sacrum is pandas 'boolean' (NA = unlabelled)."""
        return table_to_pandas(self.arrow_table(TableName.BINS), TABLES[TableName.BINS])

    @functools.cached_property
    def frames(self) -> pd.DataFrame:
        """frames.parquet as pandas."""
        return table_to_pandas(self.arrow_table(TableName.FRAMES), TABLES[TableName.FRAMES])

    def load_frames(self, subject_id: str, mmap: bool = True) -> npt.NDArray[np.uint8]:
        """One subject's frames, [rows, cols, frames_per_bin, height, width] uint8.

        Args:
            subject_id: one of `subject_ids`.
            mmap: map the file read-only instead of reading it (pages load as they are touched).

        Raises:
            SacrumDataError: the subject is not in the dataset.
            DatasetFormatError: the file is unreadable, differs from dataset.json (with `verify`, hashed
                on the first load), or its shape or dtype differs from the manifest.
        """
        if subject_id not in self.subject_ids:
            raise SacrumDataError(
                f"No subject '{subject_id}' in '{self._root}'; subjects: {list(self.subject_ids)}"
            )
        self.check_file(npz_relpath(subject_id))
        path = self._root / npz_relpath(subject_id)
        info = read_npz_info(path)
        expected = (*self.grid_shape, *self.frame_shape)
        if info.shape != expected or info.dtype != np.uint8:
            raise DatasetFormatError(
                f"'{path}' holds {info.dtype} frames of shape {info.shape}; dataset.json says uint8 "
                f"{expected}. "
                f"Run: sacrum-data validate {self._root}"
            )
        if info.data_offset is None or info.fortran_order:
            with np.load(path) as archive:
                loaded: npt.NDArray[np.uint8] = archive[FRAMES_ARRAY]
            return loaded
        if mmap:
            return np.memmap(path, dtype=np.uint8, mode="r", offset=info.data_offset, shape=expected)
        with open(path, "rb") as stream:
            stream.seek(info.data_offset)
            frames = np.fromfile(stream, dtype=np.uint8, count=math.prod(expected))
        if frames.size != math.prod(expected):
            raise DatasetFormatError(f"'{path}' is truncated. Run: sacrum-data validate {self._root}")
        return frames.reshape(expected)


def table_to_pandas(table: pa.Table, spec: TableSpec) -> pd.DataFrame:
    """A table as pandas, with nullable integer and bool columns as masked dtypes (so NA stays NA)."""
    frame: pd.DataFrame = table.to_pandas()
    for field in spec.fields:
        if field.nullable and field.type in _MASKED_DTYPES:
            column = table.select([field.name]).to_pandas(types_mapper=_MASKED_DTYPES.get)
            frame[field.name] = column[field.name]
    return frame
