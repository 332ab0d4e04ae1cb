"""Label suggestions: the predictions table read against a dataset, labels accepted from it, and their
provenance (source model, run id and threshold) kept beside the annotator and time."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

from sacrum_data.dataset import open_dataset
from sacrum_data.errors import LabelError
from sacrum_data.labels import (
    LabelMode,
    LabelRequest,
    LabelSource,
    ModelRef,
    Stamp,
    count_labels,
    label_dataset,
    read_suggestions,
    subject_labels,
    summarize_labels,
    write_labels,
)
from sacrum_data.labels.suggestions import accepted_stamps
from tests.factories import COLS, ROWS
from tests.suggestion_tables import RUN_ID, probabilities_with, write_predictions
from tests.unit.labels.labelling import labels_of, set_sacrum

SURE = {(1, 2): 0.95, (2, 2): 0.9}
"""S01: two bins clearly sacrum, every other bin clearly not."""
UNSURE = {(0, 0): 0.55, (1, 1): 0.45, (2, 3): 0.7}
"""S02: three bins near the middle."""


@pytest.fixture
def table(grids: Path, tmp_path: Path) -> Path:
    return write_predictions(
        tmp_path / "probs.parquet",
        grids,
        {"S01": probabilities_with((ROWS, COLS), SURE), "S02": probabilities_with((ROWS, COLS), UNSURE)},
    )


def test_the_table_gives_each_subject_its_bins_and_how_uncertain_they_are(grids: Path, table: Path) -> None:
    found = read_suggestions(table, open_dataset(grids))
    assert found.model == ModelRef(RUN_ID, 0.5)
    assert found.notes == ()
    s01, s02 = found.subjects["S01"], found.subjects["S02"]
    assert s01.probability.shape == (ROWS, COLS)
    assert s01.sacrum_bins(0.5) == [(1, 2), (2, 2)]
    assert s02.sacrum_bins(0.5) == [(0, 0), (2, 3)]
    assert s02.sacrum_bins(0.6) == [(2, 3)]
    assert s02.n_uncertain == 3
    assert s01.n_uncertain == 0
    assert 0 < s01.entropy_bits < s02.entropy_bits < 1
    assert [s.subject_id for s in found.ordered()] == ["S02", "S01"]  # the most uncertain first


def test_subjects_unknown_or_with_changed_frames_are_left_out_and_noted(grids: Path, tmp_path: Path) -> None:
    p = probabilities_with((ROWS, COLS), SURE)
    path = write_predictions(tmp_path / "p.parquet", grids, {"S01": p, "S02": p, "S09": p})
    table = pd.read_parquet(path)
    table.loc[table.subject_id == "S02", "frames_sha256"] = "f" * 64  # S02's frames changed since
    table.to_parquet(path, index=False)
    found = read_suggestions(path, open_dataset(grids))
    assert sorted(found.subjects) == ["S01"]
    assert any("not in the dataset: S09" in note for note in found.notes)
    assert any("frames changed since the prediction" in note and "S02" in note for note in found.notes)


@pytest.mark.parametrize(
    ("edit", "words"),
    [
        (lambda t: t.drop(columns=["p_sacrum"]), "lacks the columns p_sacrum"),
        (lambda t: t.assign(p_sacrum=1.5), "p_sacrum must be a number in 0..1"),
        (lambda t: t.assign(row=t.row + 10), "row must lie in 0..2"),
        (lambda t: t.assign(run_id=[f"r{i % 2}" for i in range(len(t))]), "run_id must have one value"),
        (lambda t: pd.concat([t, t.iloc[:1]]), "given twice"),
        (lambda t: t.iloc[:0], "has no rows"),
        (lambda t: t[t.subject_id == "S01"].assign(subject_id="S77"), "has no subject of"),
    ],
)
def test_a_bad_table_is_one_error_naming_it(grids: Path, table: Path, edit: object, words: str) -> None:
    assert callable(edit)
    edit(pd.read_parquet(table)).to_parquet(table, index=False)
    with pytest.raises(LabelError, match=r"probs\.parquet") as caught:
        read_suggestions(table, open_dataset(grids))
    assert words in str(caught.value)


def test_a_run_folder_names_its_table(grids: Path, tmp_path: Path) -> None:
    run = tmp_path / "run"
    dataset = open_dataset(grids)
    p = {"S01": probabilities_with((ROWS, COLS), SURE)}
    with pytest.raises(LabelError, match="holds no predictions table"):
        read_suggestions(run.parent, dataset)
    write_predictions(run / "predictions" / "other.parquet", grids, p)
    assert read_suggestions(run, dataset).path.name == "other.parquet"  # the only one
    write_predictions(run / "predictions" / "third.parquet", grids, p)
    with pytest.raises(LabelError, match="holds 2 tables and none for 'grids'"):
        read_suggestions(run, dataset)
    write_predictions(run / "predictions" / "grids.parquet", grids, p)
    assert read_suggestions(run, dataset).path.name == "grids.parquet"


def test_accept_above_labels_unlabelled_subjects_as_the_model(grids: Path, table: Path) -> None:
    set_sacrum(grids, "S02")  # a person's labels are never replaced
    before = labels_of(grids, "S02")
    request = LabelRequest(LabelMode.MODEL, path=table, annotator="ann", accept_above=0.6)
    result = label_dataset(grids, request)
    assert result.subjects == ("S01",)
    assert (result.n_sacrum, result.n_by_model) == (2, ROWS * COLS)
    assert any("labelled already" in note and "S02" in note for note in result.notes)
    mine = labels_of(grids, "S01")
    assert sorted(mine.index[mine.is_sacrum.astype(bool)]) == [(1, 2), (2, 2)]
    assert set(mine.label_source) == {"model"}
    assert set(mine.label_annotator) == {"ann"}
    pd.testing.assert_frame_equal(labels_of(grids, "S02"), before)
    dataset = open_dataset(grids)
    entry = dataset.history[-1]
    assert entry.parameters["model"] == {"run_id": RUN_ID, "threshold": 0.6}
    assert entry.parameters["run_threshold"] == 0.5
    (provenance,) = summarize_labels(dataset.bins, dataset.history)["S01"]
    assert provenance.source == "model"
    assert provenance.model == ModelRef(RUN_ID, 0.6)
    totals = count_labels(dataset.bins, dataset.history)
    assert (totals.by_hand, totals.by_model, totals.other) == (ROWS * COLS, {RUN_ID: ROWS * COLS}, {})
    with pytest.raises(LabelError, match="No subject to label"):
        label_dataset(grids, request)  # both labelled now


def test_a_subject_without_a_bin_above_the_threshold_is_left_for_a_person(grids: Path, table: Path) -> None:
    result = label_dataset(grids, LabelRequest(LabelMode.MODEL, path=table, accept_above=0.8))
    assert result.subjects == ("S01",)
    assert any("no bin at P(sacrum) >= 0.8" in note and "S02" in note for note in result.notes)
    with pytest.raises(LabelError, match=r"probability in 0\.\.1"):
        label_dataset(grids, LabelRequest(LabelMode.MODEL, path=table, accept_above=1.5))
    with pytest.raises(LabelError, match="No subject 'S03'"):
        label_dataset(grids, LabelRequest(LabelMode.MODEL, "S03", path=table, accept_above=0.5))


def test_an_accepted_then_edited_subject_keeps_model_where_the_bin_is_the_suggestion(
    grids: Path, table: Path
) -> None:
    dataset = open_dataset(grids)
    found = read_suggestions(table, dataset)
    suggestion = found.subjects["S02"]  # suggested: (0, 0), (2, 3)
    labels = subject_labels(dataset, "S02", [(0, 0), (1, 1)])  # (2, 3) removed, (1, 1) added
    manual = Stamp.now(LabelSource.MANUAL, "ann")
    model = Stamp(LabelSource.MODEL, "ann", manual.labelled_at, found.model)
    stamps = accepted_stamps(labels, suggestion, found.model.threshold, manual, model)
    result = write_labels(dataset, labels, stamps, parameters={"mode": "page"})
    assert result.n_by_model == ROWS * COLS - 2
    mine = labels_of(grids, "S02")
    changed = sorted(mine.index[mine.label_source == "manual"])
    assert changed == [(1, 1), (2, 3)]
    assert set(mine.label_annotator) == {"ann"}
    assert mine.labelled_at.nunique() == 1
    after = open_dataset(grids)
    assert after.history[-1].parameters["sources"] == {"manual": 2, "model": ROWS * COLS - 2}
    by_source = {p.source: p for p in summarize_labels(after.bins, after.history)["S02"]}
    assert by_source["model"].model == ModelRef(RUN_ID, 0.5)
    assert by_source["manual"].model is None
    assert by_source["model"].n_bins == ROWS * COLS - 2


def test_labels_written_before_suggestions_read_as_before(grids: Path) -> None:
    set_sacrum(grids, "S01")
    dataset = open_dataset(grids)
    (cli,) = summarize_labels(dataset.bins, dataset.history)["S01"]
    assert (cli.source, cli.model) == ("cli", None)
    assert count_labels(dataset.bins, dataset.history).by_hand == ROWS * COLS
    assert count_labels(dataset.bins).total == ROWS * COLS
    stamps = [Stamp.now(LabelSource.CLI, "a")] * 2
    with pytest.raises(LabelError, match="one stamp per label"):
        write_labels(dataset, subject_labels(dataset, "S01", []), stamps, parameters={})
