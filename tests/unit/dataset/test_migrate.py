"""Format version 2's bins past their edges, and version 1 datasets: read as version 2, validated as
version 1, migrated to version 2."""

from __future__ import annotations

import dataclasses
import datetime as dt
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from sacrum_data.cli import app
from sacrum_data.dataset import (
    FORMAT_VERSION,
    TABLES,
    TableName,
    migrate_dataset,
    open_dataset,
    update_tables,
    validate_dataset,
    write_subjects,
)
from sacrum_data.dataset.tables import write_parquet
from tests.factories import TOOL_VERSION, build_grid, read_all_bytes, rewrite_manifest

ADDED = ["frames_outside", "outside_mm"]
WHEN = pd.Timestamp(dt.datetime(2025, 3, 1, tzinfo=dt.UTC))


def _label(root: Path) -> None:
    """Mark one bin of S01 as sacrum, so that the migration has a label to keep."""
    labels = pd.DataFrame(
        {
            "subject_id": ["S01"],
            "row": [1],
            "col": [2],
            "is_sacrum": [True],
            "label_source": ["manual"],
            "label_annotator": ["ab"],
            "labelled_at": [WHEN],
        }
    )
    version = open_dataset(root).version
    update_tables(
        root, bins=labels, action="label", parameters={}, base_version=version, tool_version=TOOL_VERSION
    )


def downgrade_to_version_1(root: Path) -> None:
    """The dataset as a version-1 writer left it: bins.parquet without the columns version 2 added,
    `format_version` 1, every hash consistent."""
    path = root / TableName.BINS.file
    write_parquet(pq.read_table(path).drop_columns(ADDED), path)
    rewrite_manifest(root, lambda manifest: manifest.__setitem__("format_version", 1))


@pytest.fixture
def v1(tiny: Path) -> Path:
    _label(tiny)
    downgrade_to_version_1(tiny)
    return tiny


def test_a_version_1_dataset_is_valid_and_opens_with_no_frame_past_an_edge(v1: Path) -> None:
    assert pq.read_schema(v1 / "bins.parquet").names == list(TABLES[TableName.BINS].as_of(1).names)
    assert validate_dataset(v1) == []
    dataset = open_dataset(v1)
    assert dataset.format_version == 1
    bins = dataset.bins
    assert bins.columns.tolist() == list(TABLES[TableName.BINS].names)
    assert bins.frames_outside.dtype == np.int32
    assert (bins.frames_outside == 0).all()
    assert (bins.outside_mm == 0.0).all()
    assert int(bins.is_sacrum.fillna(False).sum()) == 1
    assert dataset.load_frames("S02").shape[:3] == dataset.grid_shape


def test_validate_checks_a_version_1_table_against_version_1(tiny: Path) -> None:
    """A version-1 manifest over version-2 tables: the extra columns are what is wrong."""
    rewrite_manifest(tiny, lambda manifest: manifest.__setitem__("format_version", 1))
    problems = validate_dataset(tiny)
    assert [(p.file, p.message) for p in problems] == [
        ("bins.parquet", "unexpected column 'frames_outside'"),
        ("bins.parquet", "unexpected column 'outside_mm'"),
    ]


def test_migrate_writes_version_2_keeps_labels_and_links_the_frames(v1: Path) -> None:
    before = open_dataset(v1)
    inodes = {p.name: p.stat().st_ino for p in (v1 / "frames").iterdir()}
    inodes["frames.parquet"] = (v1 / "frames.parquet").stat().st_ino
    old_bins = before.bins

    result = migrate_dataset(v1, tool_version=TOOL_VERSION)

    assert (result.from_format_version, result.to_format_version, result.migrated) == (1, 2, True)
    assert result.rewritten == ("bins.parquet",)
    assert result.linked == 4  # two frames files, subjects.parquet, frames.parquet
    after = open_dataset(v1)
    assert after.format_version == FORMAT_VERSION == 2
    assert after.version == result.version != before.version
    assert pq.read_schema(v1 / "bins.parquet").names == list(TABLES[TableName.BINS].names)
    pd.testing.assert_frame_equal(after.bins, old_bins)
    assert {p.name: p.stat().st_ino for p in (v1 / "frames").iterdir()} | {
        "frames.parquet": (v1 / "frames.parquet").stat().st_ino
    } == inodes
    entry = after.history[-1]
    assert (entry.action, entry.parent_version, entry.subjects) == ("migrate", before.version, ())
    assert entry.parameters == {"from_format_version": 1, "to_format_version": 2}
    assert "format version 1 -> 2" in entry.summary
    # The reader's verification passes on every file of the new version.
    assert validate_dataset(v1) == []
    for subject in after.subject_ids:
        np.testing.assert_array_equal(after.load_frames(subject), before.load_frames(subject))


def test_migrate_leaves_a_version_2_dataset_as_it_is(tiny: Path) -> None:
    files = read_all_bytes(tiny)
    result = migrate_dataset(tiny, tool_version=TOOL_VERSION)
    assert not result.migrated
    assert result.version == open_dataset(tiny).version
    assert read_all_bytes(tiny) == files


def test_a_label_edit_of_a_version_1_dataset_writes_version_2(v1: Path) -> None:
    """The bins of a split-only edit are not linked as they were: they are rewritten in version 2."""
    subjects = pd.DataFrame({"subject_id": ["S01", "S02"], "split": ["train", "test"]})
    version = open_dataset(v1).version
    update_tables(
        v1, subjects=subjects, action="split", parameters={}, base_version=version, tool_version=TOOL_VERSION
    )
    dataset = open_dataset(v1)
    assert dataset.format_version == 2
    assert validate_dataset(v1) == []
    assert (dataset.bins.frames_outside == 0).all()
    assert dataset.history[-1].summary.endswith("; format version 1 -> 2")


def test_adding_a_subject_to_a_version_1_dataset_writes_version_2(v1: Path) -> None:
    write_subjects(v1, [build_grid("S03", seed=3)], parameters={}, tool_version=TOOL_VERSION)
    dataset = open_dataset(v1)
    assert (dataset.format_version, dataset.subject_ids) == (2, ("S01", "S02", "S03"))
    assert validate_dataset(v1) == []
    assert int(dataset.bins.is_sacrum.fillna(False).sum()) == 1
    assert dataset.history[-1].summary.endswith("; format version 1 -> 2")


def test_the_migrate_command_says_what_it_did(v1: Path) -> None:
    runner = CliRunner()
    first = runner.invoke(app, ["migrate", str(v1)])
    assert first.exit_code == 0, first.output
    version = open_dataset(v1).version[:12]
    assert first.output == (
        f"{v1}: migrated format 1 -> 2, version {version}: rewrote bins.parquet, "
        "kept 4 files (hard-linked, not copied)\n"
    )
    again = runner.invoke(app, ["migrate", str(v1)])
    assert again.exit_code == 0, again.output
    assert again.output == f"{v1}: already format 2, version {version}\n"


def test_info_names_an_old_format_and_the_bins_past_their_edges(v1: Path) -> None:
    runner = CliRunner()
    result = runner.invoke(app, ["info", str(v1)])
    assert result.exit_code == 0, result.output
    assert f"format version 1, read as 2; `sacrum-data migrate {v1}` writes it as 2" in result.output
    assert "past" not in result.output


def test_info_counts_the_bins_that_take_frames_past_their_edges(tmp_path: Path) -> None:
    grid = build_grid("S01")
    outside = np.zeros(len(grid.bins), dtype=np.int32)
    outside_mm = np.zeros(len(grid.bins))
    outside[[2, 5]], outside_mm[[2, 5]] = [1, 2], [0.4, 1.23]
    flagged = dataclasses.replace(grid, bins=grid.bins.assign(frames_outside=outside, outside_mm=outside_mm))
    root = tmp_path / "grids"
    write_subjects(root, [flagged, build_grid("S02", seed=1)], parameters={}, tool_version=TOOL_VERSION)
    assert validate_dataset(root) == []
    bins = open_dataset(root).bins
    assert bins[bins.subject_id == "S01"].frames_outside.tolist() == outside.tolist()
    result = CliRunner().invoke(app, ["info", str(root)])
    assert result.exit_code == 0, result.output
    assert "  2 bins take frames past their edge (max 1.2 mm), in S01\n" in result.output
    assert "format version" not in result.output
