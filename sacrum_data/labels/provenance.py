"""Label provenance: who labelled each subject's bins, how and when, and from which model (`info`).

bins.parquet keeps, per bin, the source, the annotator and the time. Labels of source `model` carry
their run id and threshold in the history entry of the version that wrote them (its parameters:
`labelled_at` and `model: {run_id, threshold}`), found again by the bins' `labelled_at`: every bin of
one labelling run has the same instant. A dataset written before model labels existed reads as before.
"""

from __future__ import annotations

import datetime as dt
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import pandas as pd

from sacrum_data.dataset import HistoryEntry
from sacrum_data.labels.records import HAND_SOURCES, LabelSource, ModelRef


@dataclass(frozen=True)
class LabelProvenance:
    """Who labelled a subject's bins, how and when (one per source, annotator and model)."""

    source: str
    annotator: str
    n_bins: int
    last_labelled_at: dt.datetime | None
    model: ModelRef | None = None
    """Source `model`: the run and threshold; None for other sources (or a history without them)."""


@dataclass(frozen=True)
class LabelTotals:
    """Labelled bins of a dataset by origin: by hand, per model run, and the rest per source."""

    by_hand: int
    by_model: dict[str, int]
    """run id -> bins."""
    other: dict[str, int]
    """source (truth, legacy, unknown) -> bins."""

    @property
    def total(self) -> int:
        """Every labelled bin."""
        return self.by_hand + sum(self.by_model.values()) + sum(self.other.values())


def model_refs(history: Iterable[HistoryEntry]) -> dict[pd.Timestamp, ModelRef]:
    """labelled_at -> the model of the label versions that recorded one (`model` in their parameters)."""
    refs: dict[pd.Timestamp, ModelRef] = {}
    for entry in history:
        model, when = entry.parameters.get("model"), entry.parameters.get("labelled_at")
        if isinstance(model, Mapping) and isinstance(when, str):
            ref = model_ref(model)
            if ref is not None:
                refs[pd.Timestamp(when).tz_convert("UTC")] = ref
    return refs


def model_ref(values: Mapping[str, Any]) -> ModelRef | None:
    """A ModelRef from its recorded form ({run_id, threshold}), None when the record is not one."""
    run_id, threshold = values.get("run_id"), values.get("threshold")
    if isinstance(run_id, str) and isinstance(threshold, int | float):
        return ModelRef(run_id, float(threshold))
    return None


def _labelled(bins: pd.DataFrame, history: Iterable[HistoryEntry]) -> pd.DataFrame:
    """The labelled bins with source and annotator filled ('?') and their model's run id and threshold."""
    labelled = bins[bins.is_sacrum.notna()].copy()
    for column in ("label_source", "label_annotator"):
        labelled[column] = labelled[column].astype(object).fillna("?")
    refs = model_refs(history)
    is_model = labelled.label_source == str(LabelSource.MODEL)
    found = [refs.get(when) if m else None for when, m in zip(labelled.labelled_at, is_model, strict=True)]
    labelled["run_id"] = [ref.run_id if ref else "" for ref in found]
    labelled["threshold"] = [ref.threshold if ref else float("nan") for ref in found]
    return labelled


def summarize_labels(
    bins: pd.DataFrame, history: Iterable[HistoryEntry] = ()
) -> dict[str, list[LabelProvenance]]:
    """subject id -> the sources, annotators and models of its labelled bins, most bins first.

    Args:
        bins: the bins table.
        history: the dataset's history, where the models of `model` labels are recorded; without it
            those labels are summarised with no model.
    """
    labelled = _labelled(bins, history)
    summary: dict[str, list[LabelProvenance]] = {}
    keys = ["subject_id", "label_source", "label_annotator", "run_id", "threshold"]
    for (sid, source, annotator, run_id, _), group in labelled.groupby(keys, dropna=False):
        last = group.labelled_at.max()
        summary.setdefault(str(sid), []).append(
            LabelProvenance(
                str(source),
                str(annotator),
                len(group),
                None if pd.isna(last) else pd.Timestamp(last).to_pydatetime(),
                ModelRef(str(run_id), float(group.threshold.iloc[0])) if run_id else None,
            )
        )
    for entries in summary.values():
        entries.sort(key=lambda p: -p.n_bins)
    return summary


def count_labels(bins: pd.DataFrame, history: Iterable[HistoryEntry] = ()) -> LabelTotals:
    """The labelled bins of a dataset by origin (`sacrum-data info`'s "labels:" line)."""
    labelled = _labelled(bins, history)
    hand = labelled.label_source.isin([str(s) for s in HAND_SOURCES])
    model = labelled.label_source == str(LabelSource.MODEL)
    by_model = labelled[model].run_id.replace("", "?").value_counts()
    other = labelled[~hand & ~model].label_source.value_counts()
    return LabelTotals(
        by_hand=int(hand.sum()),
        by_model={str(k): int(v) for k, v in sorted(by_model.items())},
        other={str(k): int(v) for k, v in sorted(other.items())},
    )
