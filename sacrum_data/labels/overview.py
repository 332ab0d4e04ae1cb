"""A dataset at a glance (`sacrum-data info`): shapes, each subject's split, clock and label state with
its provenance, and the history of its versions."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from sacrum_data.dataset import Dataset, HistoryEntry, open_dataset
from sacrum_data.labels.provenance import LabelProvenance, LabelTotals, count_labels, summarize_labels


@dataclass(frozen=True)
class SubjectOverview:
    """One subject's split, clock and labels."""

    subject_id: str
    split: str | None
    sync_method: str
    n_bins: int
    n_labelled: int
    n_sacrum: int
    provenance: tuple[LabelProvenance, ...]


@dataclass(frozen=True)
class DatasetOverview:
    """What `sacrum-data info` shows of a dataset."""

    dataset: Dataset
    subjects: tuple[SubjectOverview, ...]
    history: tuple[HistoryEntry, ...]
    labels: LabelTotals
    """The labelled bins by origin: by hand, per model run, the rest per source."""


def describe_dataset(root: Path | str) -> DatasetOverview:
    """A dataset's subjects with their split, clock and label state, and its history.

    Raises:
        DatasetFormatError: the dataset cannot be read.
    """
    dataset = open_dataset(root)
    subjects = dataset.subjects.set_index("subject_id")
    bins = dataset.bins
    history = tuple(dataset.history)
    provenance = summarize_labels(bins, history)
    flags = bins.assign(labelled=bins.is_sacrum.notna(), sacrum=bins.is_sacrum.fillna(False).astype(bool))
    grouped = flags.groupby("subject_id")[["labelled", "sacrum"]]
    totals = {str(sid): (int(row.labelled), int(row.sacrum)) for sid, row in grouped.sum().iterrows()}
    size = {str(sid): int(n) for sid, n in grouped.size().items()}
    overview = []
    for sid in dataset.subject_ids:
        split = subjects.at[sid, "split"]
        overview.append(
            SubjectOverview(
                subject_id=sid,
                split=split if isinstance(split, str) else None,
                sync_method=str(subjects.at[sid, "sync_method"]),
                n_bins=size.get(sid, 0),
                n_labelled=totals.get(sid, (0, 0))[0],
                n_sacrum=totals.get(sid, (0, 0))[1],
                provenance=tuple(provenance.get(sid, [])),
            )
        )
    return DatasetOverview(dataset, tuple(overview), history, count_labels(bins, history))
