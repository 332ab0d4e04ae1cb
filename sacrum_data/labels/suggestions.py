"""Label suggestions: a trained stop classifier's P(sacrum) per bin, read from its predictions table.

`sacrum-train predict` writes the table (sacrum_data never imports torch); this module reads it,
checks it against a dataset, and gives per subject the probabilities, the suggested sacrum bins and how
uncertain they are. The table's columns are in docs/labels.md ("The predictions table").
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from sacrum_data.dataset import Dataset
from sacrum_data.dataset.schema import npz_relpath
from sacrum_data.errors import LabelError
from sacrum_data.labels.bins import check_subject, join_problems, listing, subject_labels
from sacrum_data.labels.records import BinLabel, ModelRef, Stamp
from sacrum_data.records import Float64Array

PREDICTIONS_DIR = "predictions"
"""RUN/predictions/<dataset folder name>.parquet: where `sacrum-train predict` writes by default."""
PREDICTION_COLUMNS = (
    "subject_id",
    "row",
    "col",
    "p_sacrum",
    "n_frames",
    "run_id",
    "threshold",
    "frames_sha256",
)
"""The columns a predictions table must have (others, e.g. p_sacrum_min and p_sacrum_max, are kept)."""
UNCERTAIN_LOW, UNCERTAIN_HIGH = 0.2, 0.8
"""A bin is uncertain when its P(sacrum) lies strictly between these (shown beside the entropy)."""


@dataclass(frozen=True)
class SubjectSuggestion:
    """One subject's suggestion: P(sacrum) per bin and what follows from it."""

    subject_id: str
    probability: Float64Array
    """[rows, cols], the mean over the bin's frames of the classifier's P(sacrum)."""

    def sacrum_bins(self, threshold: float) -> list[tuple[int, int]]:
        """The bins with P(sacrum) >= threshold, in row-major order."""
        rows, cols = np.nonzero(self.probability >= threshold)
        return [(int(r), int(c)) for r, c in zip(rows, cols, strict=True)]

    @property
    def entropy_bits(self) -> float:
        """The mean binary entropy of the bins' P(sacrum), bits (0: sure of every bin, 1: a coin)."""
        p = np.clip(self.probability, 1e-12, 1 - 1e-12)
        entropy = -(p * np.log2(p) + (1 - p) * np.log2(1 - p))
        return float(entropy.mean())

    @property
    def n_uncertain(self) -> int:
        """Bins with P(sacrum) strictly between UNCERTAIN_LOW and UNCERTAIN_HIGH."""
        p = self.probability
        return int(((p > UNCERTAIN_LOW) & (p < UNCERTAIN_HIGH)).sum())


@dataclass(frozen=True)
class Suggestions:
    """A predictions table read against a dataset: the run, its threshold and each subject's bins."""

    path: Path
    model: ModelRef
    """The run id and the threshold the run chose (0.5 where it chose none)."""
    subjects: dict[str, SubjectSuggestion]
    """Dataset subjects with predictions of their current frames."""
    frames_sha256: dict[str, str]
    """subject -> the sha256 of the frames file the probabilities were computed from."""
    notes: tuple[str, ...] = ()
    """Subjects of the table that were left out, and why."""

    def ordered(self) -> list[SubjectSuggestion]:
        """The subjects, most uncertain first (mean binary entropy, then id)."""
        return sorted(self.subjects.values(), key=lambda s: (-s.entropy_bits, s.subject_id))

    def current(self, dataset: Dataset, subject_id: str) -> SubjectSuggestion | None:
        """The subject's suggestion while its frames in `dataset` are those it was computed from."""
        found = self.subjects.get(subject_id)
        if found is None or frames_sha256(dataset, subject_id) not in (None, self.frames_sha256[subject_id]):
            return None
        return found


def frames_sha256(dataset: Dataset, subject_id: str) -> str | None:
    """The sha256 of the subject's frames file as the manifest records it (None if it records none)."""
    entry = dataset.manifest.get("files", {}).get(npz_relpath(subject_id), {})
    value = entry.get("sha256") if isinstance(entry, dict) else None
    return value if isinstance(value, str) else None


def predictions_path(source: Path, dataset: Dataset) -> Path:
    """The table a --suggest value names: the file itself, or in a run folder
    RUN/predictions/<dataset folder name>.parquet, else the folder's only table.

    Raises:
        LabelError: nothing there, or a run folder without one table to choose.
    """
    if source.is_file():
        return source
    if not source.is_dir():
        raise LabelError(f"No predictions table or run folder at '{source}'.")
    folder = source / PREDICTIONS_DIR
    named = folder / f"{dataset.root.resolve().name}.parquet"
    if named.is_file():
        return named
    tables = sorted(folder.glob("*.parquet")) if folder.is_dir() else []
    if len(tables) == 1:
        return tables[0]
    hint = f"sacrum-train predict {source} {dataset.root}"
    if not tables:
        raise LabelError(f"'{source}' holds no predictions table ({PREDICTIONS_DIR}/*.parquet); run: {hint}")
    raise LabelError(
        f"'{folder}' holds {len(tables)} tables and none for '{dataset.root.name}': "
        f"{listing(t.name for t in tables)}; pass the table's path to --suggest."
    )


def _read_table(path: Path) -> pd.DataFrame:
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        table = pq.read_table(path)
    except (OSError, pa.ArrowInvalid) as exc:
        raise LabelError(f"Cannot read the predictions table '{path}': {exc}") from exc
    missing = [c for c in PREDICTION_COLUMNS if c not in table.column_names]
    if missing:
        raise LabelError(
            f"'{path}' is not a predictions table: it lacks the columns {listing(missing)} "
            "(write one with sacrum-train predict)."
        )
    frame: pd.DataFrame = table.select(list(PREDICTION_COLUMNS)).to_pandas()
    return frame


def _check_values(path: Path, frame: pd.DataFrame, dataset: Dataset) -> list[str]:
    """Every problem of the table's values against the dataset's grid (run id and threshold once each)."""
    problems = []
    rows, cols, _ = dataset.grid_shape
    p = pd.to_numeric(frame.p_sacrum, errors="coerce")
    if bool((p.isna() | (p < 0) | (p > 1)).any()):
        problems.append("p_sacrum must be a number in 0..1 in every row")
    for name, size in (("row", rows), ("col", cols)):
        values = pd.to_numeric(frame[name], errors="coerce")
        if bool((values.isna() | (values < 0) | (values >= size)).any()):
            problems.append(f"{name} must lie in 0..{size - 1} (the dataset's {rows} x {cols} grid)")
    for name in ("run_id", "threshold"):
        if frame[name].nunique(dropna=False) != 1:
            problems.append(f"{name} must have one value in every row")
    threshold = pd.to_numeric(frame.threshold, errors="coerce").iloc[0] if len(frame) else math.nan
    if not 0 <= threshold <= 1:
        problems.append("threshold must be a number in 0..1")
    if bool(frame.duplicated(["subject_id", "row", "col"]).any()):
        problems.append("a (subject_id, row, col) is given twice")
    return problems


def _subject(frame: pd.DataFrame, subject_id: str, rows: int, cols: int) -> SubjectSuggestion | None:
    """The subject's [rows, cols] probabilities, None when the table lacks some of its bins."""
    if len(frame) != rows * cols:
        return None
    probability = np.full((rows, cols), np.nan)
    probability[frame.row.to_numpy(int), frame.col.to_numpy(int)] = frame.p_sacrum.to_numpy(float)
    return SubjectSuggestion(subject_id, probability)


def read_suggestions(source: Path | str, dataset: Dataset) -> Suggestions:
    """The predictions table at `source` (a file, or a run folder: `predictions_path`) against `dataset`.

    Subjects the dataset lacks, subjects whose frames changed since the prediction (another frames
    sha256), and subjects with some bins missing are left out and noted.

    Raises:
        LabelError: no table, a table that is not one, bad values (every problem named), or no subject in
            common with the dataset.
    """
    path = predictions_path(Path(source), dataset)
    frame = _read_table(path)
    if len(frame) == 0:
        raise LabelError(f"The predictions table '{path}' has no rows.")
    problems = _check_values(path, frame, dataset)
    if problems:
        raise LabelError(f"Cannot use the predictions table '{path}': {join_problems(problems)}.")
    model = ModelRef(str(frame.run_id.iloc[0]), float(frame.threshold.iloc[0]))
    rows, cols, _ = dataset.grid_shape
    subjects: dict[str, SubjectSuggestion] = {}
    hashes: dict[str, str] = {}
    unknown, changed, partial = [], [], []
    for sid, mine in frame.groupby("subject_id", sort=True):
        sid = str(sid)
        recorded = str(mine.frames_sha256.iloc[0])
        suggestion = _subject(mine, sid, rows, cols)
        if sid not in dataset.subject_ids:
            unknown.append(sid)
        elif frames_sha256(dataset, sid) not in (None, recorded):
            changed.append(sid)
        elif suggestion is None:
            partial.append(sid)
        else:
            subjects[sid], hashes[sid] = suggestion, recorded
    notes = [
        f"{what}: {listing(names)}"
        for what, names in (
            ("not in the dataset", unknown),
            ("frames changed since the prediction (run sacrum-train predict again)", changed),
            (f"not every one of the {rows * cols} bins predicted", partial),
        )
        if names
    ]
    if not subjects:
        raise LabelError(
            f"The predictions table '{path}' has no subject of '{dataset.root}' to suggest: "
            f"{'; '.join(notes)}."
        )
    return Suggestions(path, model, subjects, hashes, tuple(notes))


def accepted_labels(
    dataset: Dataset, suggestions: Suggestions, accept_above: float, subject_id: str | None = None
) -> tuple[list[BinLabel], list[str]]:
    """Whole-subject labels from the suggestions (`label --suggest ... --accept-above P`): bins with
    P(sacrum) >= accept_above sacrum, every other bin not sacrum.

    Subjects that have any label already are skipped (a person's labels are never replaced by a model's:
    --clear the subject first), and so are subjects with no bin at or above the threshold (left for a
    person); both are noted.

    Raises:
        LabelError: a threshold outside 0..1, an unknown subject or one without predictions, or no
            subject left to label.
    """
    if not 0 <= accept_above <= 1:
        raise LabelError(f"--accept-above must be a probability in 0..1, not {accept_above}.")
    if subject_id is not None:
        check_subject(dataset, subject_id)
        if subject_id not in suggestions.subjects:
            raise LabelError(f"'{suggestions.path}' has no predictions for '{subject_id}'.")
    bins = dataset.bins
    labelled = set(bins.subject_id[bins.is_sacrum.notna()].astype(str))
    chosen = [subject_id] if subject_id is not None else sorted(suggestions.subjects)
    labels: list[BinLabel] = []
    kept, empty = [], []
    for sid in chosen:
        sacrum = suggestions.subjects[sid].sacrum_bins(accept_above)
        if sid in labelled:
            kept.append(sid)
        elif not sacrum:
            empty.append(sid)
        else:
            labels.extend(subject_labels(dataset, sid, sacrum))
    notes = [
        f"{what}: {listing(names)}"
        for what, names in (
            ("skipped, labelled already (--clear a subject to label it from the model)", kept),
            (f"skipped, no bin at P(sacrum) >= {accept_above:g} (left for a person)", empty),
        )
        if names
    ]
    if not labels:
        raise LabelError(f"No subject to label from '{suggestions.path}': {'; '.join(notes)}.")
    return labels, notes


def accepted_stamps(
    labels: Sequence[BinLabel], suggestion: SubjectSuggestion, threshold: float, manual: Stamp, model: Stamp
) -> list[Stamp]:
    """One stamp per label of a subject whose suggestions were accepted: `model` where the label is the
    suggestion (sacrum exactly where P(sacrum) >= threshold), `manual` where the annotator changed it."""
    suggested = suggestion.probability >= threshold
    return [
        model
        if label.is_sacrum is not None and label.is_sacrum == bool(suggested[label.row, label.col])
        else manual
        for label in labels
    ]
