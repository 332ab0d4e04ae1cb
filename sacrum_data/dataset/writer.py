"""Writing grid datasets: subjects added or replaced, labels and splits updated; each write a new version.

Every write is committed atomically by `commit.py` (write lock, staging folder, fsync, swap) and appends
one history entry; frames of subjects that a write does not touch are hard-linked, never rewritten.
Subjects are staged one at a time (`staged.py`): `subjects_write` lets a caller stage each as it is made
(ingest's workers do), `write_subjects` stages grids it is given.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd
import pyarrow as pa

from sacrum_data.dataset.commit import VersionPlan, commit_version, history_entry, writing_version
from sacrum_data.dataset.reader import Dataset, GridShape, find_leftovers, open_dataset, read_manifest
from sacrum_data.dataset.rows import SubjectGrid
from sacrum_data.dataset.schema import (
    BINS,
    CONVENTIONS,
    FORMAT_VERSION,
    FRAMES,
    FRAMES_DIR,
    MANIFEST_NAME,
    SUBJECTS,
    HistoryAction,
    TableName,
    tables_changed_since,
)
from sacrum_data.dataset.staged import StagedSubject, read_staged_tables, stage_subject
from sacrum_data.dataset.subject_plan import (
    GridEntry,
    check_grid_shapes,
    plan_subjects,
    subjects_provenance,
    summarize_subjects,
)
from sacrum_data.dataset.tables import apply_edits
from sacrum_data.dataset.validate import find_table_problems
from sacrum_data.errors import DatasetFormatError, SacrumDataError, StaleVersionError


@dataclass(frozen=True)
class DatasetInfo:
    """What a write did: the new version and which subjects it added, replaced and kept."""

    root: Path
    version: str
    subjects: tuple[str, ...]
    added: tuple[str, ...] = ()
    replaced: tuple[str, ...] = ()
    kept: tuple[str, ...] = ()
    labels_dropped: tuple[str, ...] = ()
    """Replaced subjects whose source changed, so their labels and split were dropped."""


def existing_source_hashes(root: Path | str) -> dict[str, str]:
    """subject id -> source hash of the dataset at `root`; {} when there is none yet."""
    root = Path(root)
    if not (root / MANIFEST_NAME).is_file() and not find_leftovers(root)[0]:
        return {}
    return open_dataset(root).source_hashes()


def _open_existing(root: Path) -> Dataset | None:
    if (root / MANIFEST_NAME).is_file():
        return open_dataset(root)
    if root.is_dir() and not any(root.iterdir()):
        return None
    if root.exists():
        raise DatasetFormatError(
            f"'{root}' exists and is not a sacrum-nav grid dataset (no {MANIFEST_NAME}); "
            "choose another folder or empty this one."
        )
    if find_leftovers(root)[0]:
        read_manifest(root)  # raises, saying how to restore the previous version
    return None


class SubjectsWrite:
    """A write of subjects in progress (`subjects_write`): the dataset as it is, the staging folder to
    stage subjects into (`stage_subject`, from any process), and the commit of those staged."""

    def __init__(self, root: Path, staging: Path, existing: Dataset | None) -> None:
        self.root = root
        self.staging = staging
        """The new version's staging folder: give it to `stage_subject`."""
        self.existing = existing
        """The dataset before this write (None: there is none yet)."""

    def source_hashes(self) -> dict[str, str]:
        """subject id -> source hash of the dataset before this write."""
        return self.existing.source_hashes() if self.existing else {}

    def commit(
        self,
        staged: Sequence[StagedSubject],
        *,
        parameters: Mapping[str, Any],
        tool_version: str,
        keep_labels_if_unchanged: bool = True,
        action: str = HistoryAction.INGEST,
        conventions: Mapping[str, str] | None = None,
    ) -> DatasetInfo:
        """Write the staged subjects (added or replaced; the others kept) as the new version.

        Raises:
            DatasetFormatError: the grids do not share the dataset's shape, or the tables do not fit.
        """
        existing, root = self.existing, self.root
        if not staged:
            if existing is None:
                raise DatasetFormatError(
                    f"Nothing to write to '{root}': no subjects given and no dataset there yet."
                )
            return DatasetInfo(root, existing.version, existing.subject_ids, kept=existing.subject_ids)
        grid_shape, frame_shape = check_grid_shapes(
            [GridEntry(s.subject_id, s.frames_shape) for s in staged], existing
        )
        new_tables = {s.subject_id: read_staged_tables(self.staging, s.subject_id) for s in staged}
        plan, report = plan_subjects(staged, new_tables, existing, keep_labels_if_unchanged)
        subject_ids = tuple(sorted([*report.added, *report.replaced, *report.kept]))
        _raise_table_problems(root, plan.tables, grid_shape, subject_ids)
        base = existing.manifest if existing else {}
        sections = {
            "grid": grid_shape._asdict(),
            "frame": {**frame_shape._asdict(), "dtype": "uint8"},
            "conventions": dict(conventions or base.get("conventions") or CONVENTIONS),
            "subjects": list(subject_ids),
            "provenance": subjects_provenance(base.get("provenance", {}), staged, subject_ids, tool_version),
        }
        entry = history_entry(action, tool_version, parameters, [*report.added, *report.replaced])
        entry["summary"] = summarize_subjects(str(action), report) + _format_note(existing)
        manifest = commit_version(root, plan, base, sections, entry, staging=self.staging)
        return DatasetInfo(
            root,
            manifest["dataset_version"],
            subject_ids,
            added=tuple(report.added),
            replaced=tuple(report.replaced),
            kept=tuple(report.kept),
            labels_dropped=tuple(report.dropped),
        )


@contextmanager
def subjects_write(root: Path | str) -> Iterator[SubjectsWrite]:
    """Start a write of subjects into the dataset at `root` (created when absent or empty): the write
    lock is held and the staging folder exists for the block; nothing changes unless it commits.

    Raises:
        DatasetFormatError: `root` is something other than a dataset, or a write died in its swap.
        DatasetLockedError: another process is writing the dataset.
        OSError: the output cannot be written (a read-only folder, a file in the way).
    """
    root = Path(root)
    with writing_version(root) as staging:
        yield SubjectsWrite(root, staging, _open_existing(root))


def write_subjects(
    root: Path | str,
    grids: Sequence[SubjectGrid],
    *,
    parameters: Mapping[str, Any],
    tool_version: str,
    keep_labels_if_unchanged: bool = True,
    action: str = HistoryAction.INGEST,
    conventions: Mapping[str, str] | None = None,
) -> DatasetInfo:
    """Create a dataset, or add and replace subjects in one; subjects not in `grids` are kept as they are.

    A replaced subject whose source_hash is unchanged keeps its labels and split (unless its grid
    brings its own, or `keep_labels_if_unchanged` is False); one whose source changed loses them, and
    the history summary says so.

    Args:
        root: the dataset folder (created when absent or empty).
        grids: the subjects to add or replace, each with the dataset's grid and frame shape.
        parameters: the run's parameters, recorded in the history entry.
        tool_version: the sacrum-nav version that made the grids.
        keep_labels_if_unchanged: carry labels and split over for replaced subjects with the same source.
        action: the history action (ingest, import-legacy, ...).
        conventions: the grid's conventions; default: the existing dataset's, else CONVENTIONS.

    Raises:
        DatasetFormatError: a grid does not fit the schema or the dataset's shape (every problem listed),
            or `root` is something other than a dataset.
        DatasetLockedError: another process is writing the dataset.
    """
    with subjects_write(root) as write:
        if grids:
            entries = [GridEntry(g.subject_id, tuple(g.frames.shape), str(g.frames.dtype)) for g in grids]
            check_grid_shapes(entries, write.existing)
        staged, problems = [], []
        for grid in grids:
            try:
                staged.append(stage_subject(write.staging, grid))
            except DatasetFormatError as exc:
                problems.append(str(exc))
        if problems:
            raise DatasetFormatError(" ".join(problems))
        return write.commit(
            staged,
            parameters=parameters,
            tool_version=tool_version,
            keep_labels_if_unchanged=keep_labels_if_unchanged,
            action=action,
            conventions=conventions,
        )


def _format_note(existing: Dataset | None) -> str:
    """What a history summary adds when the write changes the dataset's format version."""
    if existing is None or existing.format_version == FORMAT_VERSION:
        return ""
    return f"; format version {existing.format_version} -> {FORMAT_VERSION}"


def _raise_table_problems(
    root: Path, tables: Mapping[TableName, pa.Table], grid: GridShape, subject_ids: Sequence[str]
) -> None:
    problems = find_table_problems(tables, grid, subject_ids)
    if problems:
        raise DatasetFormatError(f"Cannot write '{root}': " + "; ".join(str(p) for p in problems) + ".")


def update_tables(
    root: Path | str,
    *,
    bins: pd.DataFrame | None = None,
    subjects: pd.DataFrame | None = None,
    action: str,
    parameters: Mapping[str, Any],
    base_version: str,
    tool_version: str,
) -> DatasetInfo:
    """Change labels (bins) or splits (subjects) in a new version; frames are not rewritten.

    Args:
        root: the dataset folder.
        bins: rows keyed by subject_id, row, col, with the label columns to set (is_sacrum,
            label_source, label_annotator, labelled_at); other columns, if present, must hold the
            dataset's values. Bins not given keep their labels; a label column not given is kept.
        subjects: rows keyed by subject_id with the split to set; the same rules.
        action: the history action (label, split, ...).
        parameters: recorded in the history entry.
        base_version: the dataset version the edit was made on.
        tool_version: the sacrum-nav version making the edit.

    Raises:
        StaleVersionError: the dataset is no longer at `base_version`.
        DatasetFormatError: an edit names unknown rows or columns, changes a column that is not
            editable, or has the wrong dtype (every problem listed).
    """
    root = Path(root)
    dataset = open_dataset(root)
    if dataset.version != base_version:
        raise StaleVersionError(
            f"'{root}' is at version {dataset.version[:12]}, not {base_version[:12]} that the edit was made "
            "on; re-open the dataset and redo the edit."
        )
    if bins is None and subjects is None:
        raise SacrumDataError("update_tables needs bins or subjects to change.")
    files = dataset.manifest["files"]
    plan = VersionPlan(
        linked={rel: entry for rel, entry in files.items() if rel.startswith(f"{FRAMES_DIR}/")}
    )
    rewrite = tables_changed_since(dataset.format_version)  # an older format's are written in this one
    touched: set[str] = set()
    notes = []
    for spec, edits in ((BINS, bins), (SUBJECTS, subjects), (FRAMES, None)):
        if edits is None and spec.name not in rewrite:
            plan.linked[spec.name.file] = files.get(spec.name.file)
            continue
        plan.tables[spec.name] = dataset.arrow_table(spec.name)
        if edits is None:
            continue
        plan.tables[spec.name], changed = apply_edits(
            spec, plan.tables[spec.name], edits, context=f"Cannot update {spec.name.file} of '{root}'"
        )
        touched |= changed
        notes.append(f"{spec.name.file}: {len(edits)} row(s) given, changed in {sorted(changed) or 'none'}")
    _raise_table_problems(root, plan.tables, dataset.grid_shape, dataset.subject_ids)
    entry = history_entry(action, tool_version, parameters, sorted(touched))
    entry["summary"] = f"{action}: " + "; ".join(notes) + _format_note(dataset)
    manifest = commit_version(root, plan, dataset.manifest, {}, entry)
    return DatasetInfo(root, manifest["dataset_version"], dataset.subject_ids, kept=dataset.subject_ids)
