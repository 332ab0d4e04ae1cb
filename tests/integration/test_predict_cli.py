"""`sacrum-train predict` end to end: a stop classifier's P(sacrum) per bin as the documented table, read by
`sacrum-data label --suggest` (a run folder or the table) to label subjects as the model suggests."""

from __future__ import annotations

import json
import shutil
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner, Result

from sacrum_data.cli import app as data_app
from sacrum_data.dataset import open_dataset
from sacrum_data.labels import read_suggestions
from sacrum_train.cli import app as train_app
from sacrum_train.data import resize_frames
from sacrum_train.predict import SCHEMA, frame_probabilities, load_stop_model
from tests.train_fixtures import COLS, FRAMES_PER_BIN, GOALS, ROWS, one_torch_thread, write_train_dataset

runner = CliRunner()


@pytest.fixture(autouse=True, scope="module")
def _one_thread() -> Iterator[None]:
    yield from one_torch_thread()


@pytest.fixture(scope="module")
def work(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("predict_cli")


@pytest.fixture(scope="module")
def run(work: Path) -> Path:
    """A stop classifier trained through the CLI at 16 x 16 on S01, S02 (S03 val, S04 test)."""
    grids = write_train_dataset(work / "labelled")
    out = work / "classifier"
    _ok(train_app, "classifier", grids, "--out", out, "--steps", "40", "--image-size", "16x16", "--quiet")
    return out


def _ok(app: object, *args: str | Path) -> Result:
    result = runner.invoke(app, [str(a) for a in args])  # type: ignore[arg-type]
    assert result.exit_code == 0, f"{result.output}\n{result.exception!r}"
    return result


def test_predict_writes_the_documented_table(run: Path, work: Path) -> None:
    grids = write_train_dataset(work / "unlabelled", label=False, split=False)
    result = _ok(train_app, "predict", run, grids, "--quiet")
    path = run / "predictions" / "unlabelled.parquet"
    assert f"wrote {path}: {4 * ROWS * COLS} bins of 4 subjects, model run classifier@" in result.output
    assert "threshold 0.5" in result.output
    table = pq.read_table(path)
    assert table.schema.remove_metadata() == SCHEMA
    metadata = json.loads(table.schema.metadata[b"sacrum_nav"])
    assert (metadata["format"], metadata["format_version"]) == ("sacrum-nav-predictions", 1)
    assert metadata["run"]["threshold_source"] == "default"
    frame = table.to_pandas()
    dataset = open_dataset(grids)
    assert len(frame) == 4 * ROWS * COLS
    assert frame.run_id.nunique() == 1
    assert frame.run_id.iloc[0].startswith("classifier@")
    assert set(frame.threshold) == {0.5}
    assert set(frame.n_frames) == {FRAMES_PER_BIN}
    assert frame.p_sacrum.between(0, 1).all()
    assert (frame.p_sacrum_min <= frame.p_sacrum).all()
    assert (frame.p_sacrum <= frame.p_sacrum_max + 1e-12).all()
    for sid, mine in frame.groupby("subject_id"):
        assert set(mine.frames_sha256) == {dataset.manifest["files"][f"frames/{sid}.npz"]["sha256"]}
    # p_sacrum is the mean over the bin's frames of each frame's P(sacrum)
    model = load_stop_model(run)
    frames = resize_frames(np.asarray(dataset.load_frames("S02")), model.image_size)
    per_frame = frame_probabilities(model.classifier, frames, "cpu")
    mine = frame[frame.subject_id == "S02"].sort_values(["row", "col"])
    np.testing.assert_allclose(mine.p_sacrum.to_numpy(), per_frame.mean(axis=2).ravel(), atol=1e-6)
    # the model learnt the bright sacrum frames: the sacrum bins are the most probable ones
    found = read_suggestions(path, dataset)
    for sid, cells in GOALS.items():
        p = found.subjects[sid].probability
        assert min(p[c] for c in cells) > np.median(p), sid


def test_label_suggest_accept_above_from_the_run_folder(run: Path, work: Path) -> None:
    grids = write_train_dataset(work / "to-label", label=False, split=False)
    _ok(train_app, "predict", run, grids, "--quiet")
    result = _ok(data_app, "label", grids, "--suggest", run, "--accept-above", "0.5", "--annotator", "ann")
    assert "(model, by ann, model run classifier@" in result.output
    bins = open_dataset(grids).bins
    labelled = bins[bins.is_sacrum.notna()]
    assert len(labelled) > 0
    assert set(labelled.label_source) == {"model"}
    info = _ok(data_app, "info", grids).output
    assert f"labels: {len(labelled)} bins: 0 by hand, {len(labelled)} from model run classifier@" in info
    assert "bins model by ann (model run classifier@" in info


def test_an_ms_dqn_run_gives_its_stop_classifier_and_tuned_threshold(run: Path, work: Path) -> None:
    ms = work / "ms-dqn"
    (ms / "checkpoints").mkdir(parents=True)
    shutil.copyfile(run / "checkpoints" / "best.pt", ms / "checkpoints" / "stop_classifier.pt")
    info = json.loads((run / "run.json").read_text())
    info["kind"] = "ms-dqn"
    info["config"] |= {"stop_threshold": 0.8, "tune_stop_threshold": True}
    (ms / "run.json").write_text(json.dumps(info))
    model = load_stop_model(ms)
    assert (model.threshold, model.threshold_source) == (0.8, "tuned")
    assert model.run_id.startswith("ms-dqn@")
    grids = work / "labelled"
    out = work / "ms.parquet"
    _ok(train_app, "predict", ms, grids, "--out", out, "--quiet")
    assert set(pd.read_parquet(out).threshold) == {0.8}


def test_a_run_without_a_stop_classifier_is_one_line(run: Path, work: Path) -> None:
    other = work / "cnn-like"
    other.mkdir()
    info = json.loads((run / "run.json").read_text())
    (other / "run.json").write_text(json.dumps({**info, "kind": "v-dqn"}))
    result = runner.invoke(train_app, ["predict", str(other), str(work / "labelled")])
    assert result.exit_code == 1, result.output
    assert result.stderr.startswith("error: ")
    assert "v-dqn run, which has no stop classifier" in result.stderr
    assert len(result.stderr.splitlines()) == 1
    result = runner.invoke(train_app, ["predict", str(work / "nothing"), str(work / "labelled")])
    assert result.exit_code == 1
    assert "is not a sacrum-train run folder" in result.stderr
