"""Labelling runs without the page: a request (set, clear, CSV, truth, model) becomes one dataset version.

Every label carries a `Stamp` (who, when, how; for model labels, which run at which threshold). Each
labelling run makes exactly one new dataset version through `update_tables`, based on the version it
read, so a concurrent change is refused (`StaleVersionError`) instead of overwritten. The semantics are
in docs/labels.md.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from sacrum_data import __version__
from sacrum_data.dataset import Dataset, HistoryAction, open_dataset, update_tables
from sacrum_data.errors import LabelError
from sacrum_data.labels.bins import cleared_labels, join_problems, subject_labels
from sacrum_data.labels.csv import read_labels_csv
from sacrum_data.labels.records import BinLabel, LabelSource, ModelRef, Stamp, default_annotator
from sacrum_data.labels.suggestions import accepted_labels, read_suggestions
from sacrum_data.labels.truth import TRUTH_ANNOTATOR, read_truth_labels


class LabelMode(StrEnum):
    """What one labelling run does."""

    SET = "set"
    CLEAR = "clear"
    CSV = "csv"
    TRUTH = "truth"
    MODEL = "model"


@dataclass(frozen=True)
class LabelRequest:
    """One labelling run (`sacrum-data label`): the mode and what it needs."""

    mode: LabelMode
    subject_id: str | None = None
    """The subject (set, clear); for truth: only this subject (default: every one with truth)."""
    sacrum_bins: tuple[tuple[int, int], ...] = ()
    """set: the subject's sacrum bins as (row, col); every other bin becomes not-sacrum."""
    path: Path | None = None
    """csv: the labels CSV; truth: the truth folder (RAW/_truth, or RAW holding _truth/); model: the
    predictions table of `sacrum-train predict`, or its run folder."""
    annotator: str | None = None
    """Who labels; default: the login name (truth: synth-truth)."""
    accept_above: float | None = None
    """model: bins with P(sacrum) >= this are sacrum, the others not (unlabelled subjects only)."""


@dataclass(frozen=True)
class LabelResult:
    """What a labelling run wrote."""

    root: Path
    version: str
    parent_version: str
    subjects: tuple[str, ...]
    """The subjects whose bins were given (changed or not)."""
    n_sacrum: int
    n_not_sacrum: int
    n_cleared: int
    stamp: Stamp
    """The stamp of the labels (of the first label, where a run wrote several stamps)."""
    notes: tuple[str, ...] = ()
    """What was skipped, and why."""
    n_by_model: int = 0
    """Labels of source `model`."""


def parse_bin_list(text: str) -> tuple[tuple[int, int], ...]:
    """'r,c r,c ...' (spaces or ';' between bins) as (row, col) pairs; '' is no bins.

    Raises:
        LabelError: a part that is not two integers joined by a comma (all such parts named).
    """
    bins: list[tuple[int, int]] = []
    bad: list[str] = []
    for token in (t for t in re.split(r"[\s;]+", text.strip()) if t):
        match = re.fullmatch(r"(-?\d+),(-?\d+)", token)
        if match is None:
            bad.append(repr(token))
        else:
            bins.append((int(match[1]), int(match[2])))
    if bad:
        raise LabelError(
            f"Cannot read the bins {join_problems(bad)}: give row,col pairs separated by spaces, "
            "e.g. '5,7 5,8 6,7'."
        )
    return tuple(bins)


def _stamps(labels: Sequence[BinLabel], stamp: Stamp | Sequence[Stamp]) -> list[Stamp]:
    """One stamp per label: the one given, or the given list (as long as the labels)."""
    if isinstance(stamp, Stamp):
        return [stamp] * len(labels)
    if len(stamp) != len(labels):
        raise LabelError(f"{len(stamp)} stamps for {len(labels)} labels: give one stamp per label.")
    return list(stamp)


def label_edits(labels: Sequence[BinLabel], stamp: Stamp | Sequence[Stamp]) -> pd.DataFrame:
    """bins.parquet edits for `update_tables`: the label columns of the given bins (cleared bins: null);
    `stamp` is every label's, or one per label."""
    stamps = _stamps(labels, stamp)
    labelled = [label.is_sacrum is not None for label in labels]
    when = [pd.Timestamp(s.labelled_at).tz_convert("UTC") for s in stamps]
    return pd.DataFrame(
        {
            "subject_id": [label.subject_id for label in labels],
            "row": [label.row for label in labels],
            "col": [label.col for label in labels],
            "is_sacrum": pd.array([label.is_sacrum for label in labels], dtype="boolean"),
            "label_source": [str(s.source) if x else None for s, x in zip(stamps, labelled, strict=True)],
            "label_annotator": [s.annotator if x else None for s, x in zip(stamps, labelled, strict=True)],
            "labelled_at": pd.Series(when, dtype="datetime64[us, UTC]").where(np.array(labelled, dtype=bool)),
        }
    )


def _recorded_stamps(stamps: Sequence[Stamp]) -> dict[str, Any]:
    """The history parameters of a run's stamps: source, annotator, time and the model, if any; a run of
    several sources also counts its labels per source."""
    first = stamps[0]
    recorded: dict[str, Any] = {
        "source": str(first.source),
        "annotator": first.annotator,
        "labelled_at": first.labelled_at.isoformat(),
    }
    models = {s.model for s in stamps if s.model is not None}
    if len(models) > 1 or len({s.labelled_at for s in stamps}) > 1:
        raise LabelError("One labelling run has one time and at most one model.")
    if models:
        model: ModelRef = models.pop()
        recorded["model"] = {"run_id": model.run_id, "threshold": model.threshold}
    sources = pd.Series([str(s.source) for s in stamps]).value_counts()
    if len(sources) > 1:
        recorded["sources"] = {str(k): int(v) for k, v in sorted(sources.items())}
    return recorded


def write_labels(
    dataset: Dataset,
    labels: Sequence[BinLabel],
    stamp: Stamp | Sequence[Stamp],
    *,
    parameters: Mapping[str, Any],
    notes: Sequence[str] = (),
    tool_version: str = __version__,
) -> LabelResult:
    """Store labels in one new version of the dataset, based on the version `dataset` was read at.

    `stamp` is every label's, or one per label (e.g. a page save of accepted suggestions: `model` where
    the bin kept the suggestion, `manual` where the annotator changed it); the stamps of one run share
    their time and at most one model, recorded in the history entry (see `provenance`).

    Raises:
        StaleVersionError: the dataset changed since `dataset` was opened.
        LabelError: no labels given, or stamps that do not fit them.
    """
    if not labels:
        raise LabelError(f"No labels to write to '{dataset.root}'.")
    stamps = _stamps(labels, stamp)
    recorded = {**parameters, **_recorded_stamps(stamps)}
    if notes:
        recorded["notes"] = list(notes)
    info = update_tables(
        dataset.root,
        bins=label_edits(labels, stamp),
        action=HistoryAction.LABEL,
        parameters=recorded,
        base_version=dataset.version,
        tool_version=tool_version,
    )
    values = [label.is_sacrum for label in labels]
    by_model = sum(
        s.source is LabelSource.MODEL and v is not None for s, v in zip(stamps, values, strict=True)
    )
    return LabelResult(
        root=dataset.root,
        version=info.version,
        parent_version=dataset.version,
        subjects=tuple(sorted({label.subject_id for label in labels})),
        n_sacrum=values.count(True),
        n_not_sacrum=values.count(False),
        n_cleared=values.count(None),
        stamp=stamps[0],
        notes=tuple(notes),
        n_by_model=by_model,
    )


def _need(request: LabelRequest, what: str) -> str:
    if request.subject_id is None:
        raise LabelError(f"Labelling mode '{request.mode}' needs a subject (--subject); {what}.")
    return request.subject_id


def label_dataset(root: Path | str, request: LabelRequest, *, tool_version: str = __version__) -> LabelResult:
    """Run one labelling request on the dataset at `root`: read it, build the labels, write one version.

    Raises:
        LabelError: the request does not fit the dataset (see `bins`, `csv` and `truth`); nothing is written.
        StaleVersionError: the dataset changed while the labels were prepared.
        DatasetFormatError: no dataset at `root`.
    """
    dataset = open_dataset(root)
    annotator = request.annotator or default_annotator()
    notes: list[str] = []
    parameters: dict[str, Any] = {"mode": str(request.mode)}
    if request.mode is LabelMode.SET:
        subject_id = _need(request, "--set lists its sacrum bins")
        labels = subject_labels(dataset, subject_id, request.sacrum_bins)
        parameters |= {"subject": subject_id, "bins": [list(b) for b in sorted(set(request.sacrum_bins))]}
        source = LabelSource.CLI
    elif request.mode is LabelMode.CLEAR:
        subject_id = _need(request, "--clear unlabels one subject")
        labels = cleared_labels(dataset, subject_id)
        parameters["subject"] = subject_id
        source = LabelSource.CLI
    elif request.mode is LabelMode.CSV:
        if request.path is None or request.subject_id is not None:
            raise LabelError("Labelling from a CSV needs its path and no --subject (the file names them).")
        labels = read_labels_csv(request.path, dataset)
        parameters["file"] = str(request.path)
        source = LabelSource.CSV
    elif request.mode is LabelMode.MODEL:
        if request.path is None or request.accept_above is None:
            raise LabelError("Labelling from a model needs its predictions (--suggest) and --accept-above.")
        suggestions = read_suggestions(request.path, dataset)
        labels, notes = accepted_labels(dataset, suggestions, request.accept_above, request.subject_id)
        notes = [*suggestions.notes, *notes]
        model = ModelRef(suggestions.model.run_id, request.accept_above)
        parameters |= {"suggestions": str(suggestions.path), "run_threshold": suggestions.model.threshold}
        return write_labels(
            dataset,
            labels,
            Stamp.now(LabelSource.MODEL, annotator, model),
            parameters=parameters,
            notes=notes,
            tool_version=tool_version,
        )
    else:
        if request.path is None:
            raise LabelError("Labelling from truth needs the truth folder (RAW/_truth).")
        labels, notes = read_truth_labels(request.path, dataset, request.subject_id)
        parameters["truth"] = str(request.path)
        source, annotator = LabelSource.TRUTH, request.annotator or TRUTH_ANNOTATOR
    stamp = Stamp.now(source, annotator)
    return write_labels(dataset, labels, stamp, parameters=parameters, notes=notes, tool_version=tool_version)
