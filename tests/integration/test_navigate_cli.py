"""`sacrum-train navigate` on the demo cohort: the tiny cohort ingested, labelled from its truth, split, a CNN
trained on it for a few updates, then driven off the grid over its test subject beside its grid figures."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import pandas as pd
import pytest
from typer.testing import CliRunner, Result

from sacrum_data.cli import app as data_app
from sacrum_train.cli import app as train_app
from tests.train_fixtures import one_torch_thread

runner = CliRunner()


@pytest.fixture(autouse=True, scope="module")
def _one_thread() -> Iterator[None]:
    yield from one_torch_thread()


def _ok(app: object, *args: str | Path) -> Result:
    result = runner.invoke(app, [str(a) for a in args])  # type: ignore[arg-type]
    assert result.exit_code == 0, f"{result.output}\n{result.exception!r}"
    return result


@pytest.fixture(scope="module")
def cnn_run(tiny_cohort: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A CNN run (4 updates, 16 x 16) on the tiny cohort's grids: S01-S03, one of them the test subject."""
    work = tmp_path_factory.mktemp("navigate")
    grids = work / "grids"
    _ok(data_app, "ingest", tiny_cohort, "--out", grids, "--quiet")
    _ok(data_app, "label", grids, "--from-truth", tiny_cohort / "_truth")
    _ok(data_app, "split", grids, "--val", "1", "--test", "1")
    _ok(train_app, "cnn", grids, "--out", work / "cnn", "--steps", "4", "--image-size", "16x16", "--quiet")
    return work / "cnn"


def test_navigate_drives_the_test_subject_beside_its_grid_figures(cnn_run: Path, tmp_path: Path) -> None:
    out = tmp_path / "nav"
    args = ("--synth-seed", "1", "--preset", "tiny", "--out", out, "--split", "test")
    result = _ok(train_app, "navigate", cnn_run, *args, "--noise-mm", "0,2", "--max-actions", "4", "--quiet")
    assert "cnn, noise 0 mm / 0 deg: reachability" in result.output
    assert "oracle, noise 2 mm / 2 deg: reachability" in result.output
    assert "grid, same subjects: reachability" in result.output
    for name in (
        "navigation.json",
        "runs.csv",
        "per_subject.csv",
        "noise.json",
        "noise.md",
        "trajectories.png",
    ):
        assert (out / name).is_file(), name
    document = json.loads((out / "navigation.json").read_text(encoding="utf-8"))
    test_subject = json.loads((cnn_run / "run.json").read_text(encoding="utf-8"))["dataset"]["splits"]["test"]
    assert document["subjects"] == test_subject
    assert document["grid"]["summary"]["runs"] == 165
    assert [r["subject"] for r in document["grid"]["per_subject"]] == test_subject
    assert [(r["policy"], r["noise_mm"]) for r in document["noise"]] == [
        ("cnn", 0.0),
        ("oracle", 0.0),
        ("cnn", 2.0),
        ("oracle", 2.0),
    ]
    runs = pd.read_csv(out / "runs.csv")
    assert len(runs) == 4 * 165
    assert (runs["n_actions_taken"] <= 4).all()
    assert "| policy | noise_mm |" in (out / "noise.md").read_text(encoding="utf-8")


def test_another_cohort_has_no_grid_figures(cnn_run: Path, tmp_path: Path) -> None:
    args = ("--synth-seed", "2", "--preset", "tiny", "--out", tmp_path / "nav", "--subjects", "S02")
    result = _ok(
        train_app, "navigate", cnn_run, *args, "--noise-mm", "1", "--max-actions", "2", "--no-oracle"
    )
    assert "no grid figures: no subject of" in result.output
    document = json.loads((tmp_path / "nav" / "navigation.json").read_text(encoding="utf-8"))
    assert document["grid"] is None
    assert document["subject_indices"] == [1]
    assert [r["policy"] for r in document["noise"]] == ["cnn"]


def test_bad_input_is_one_line(cnn_run: Path, tmp_path: Path) -> None:
    args = ("--synth-seed", "1", "--out", tmp_path / "nav")
    result = runner.invoke(train_app, ["navigate", str(cnn_run), *map(str, args), "--preset", "nope"])
    assert result.exit_code == 2
    assert "Unknown preset 'nope'" in result.output
    result = runner.invoke(
        train_app, ["navigate", str(cnn_run), *map(str, args), "--preset", "tiny", "--noise-mm", "a"]
    )
    assert result.exit_code == 2
    assert "--noise-mm must be numbers" in result.output
    result = runner.invoke(train_app, ["navigate", str(tmp_path), *map(str, args), "--preset", "tiny"])
    assert result.exit_code == 1
    assert "is not a sacrum-train run folder" in result.output
