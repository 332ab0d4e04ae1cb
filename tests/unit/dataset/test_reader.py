"""open_dataset and Dataset: clear errors for what is not a dataset, lazy tables, mapped frames."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pytest

from sacrum_data.dataset import TABLES, TableName, open_dataset
from sacrum_data.dataset.reader import read_npz_info
from sacrum_data.errors import DatasetFormatError, SacrumDataError
from tests.factories import COLS, HEIGHT, ROWS, WIDTH, K, build_grid, rewrite_manifest


def test_missing_folder_is_named(tmp_path: Path) -> None:
    with pytest.raises(
        DatasetFormatError, match=f"No dataset at '{tmp_path / 'nope'}': the folder does not exist"
    ):
        open_dataset(tmp_path / "nope")


def test_folder_without_manifest_is_not_a_dataset(tmp_path: Path) -> None:
    with pytest.raises(
        DatasetFormatError, match=f"'{tmp_path}' is not a sacrum-nav grid dataset: it has no dataset"
    ):
        open_dataset(tmp_path)


def test_unreadable_manifest_is_named(tiny: Path) -> None:
    (tiny / "dataset.json").write_text("{not json")
    with pytest.raises(DatasetFormatError, match=r"Cannot read '.*dataset.json'.*sacrum-data validate"):
        open_dataset(tiny)


def _set_format_version(root: Path, version: object) -> None:
    def edit(manifest: dict[str, object]) -> None:
        manifest["format_version"] = version

    rewrite_manifest(root, edit)


def test_newer_format_version_says_upgrade(tiny: Path) -> None:
    _set_format_version(tiny, 3)
    with pytest.raises(
        DatasetFormatError, match=r"is format version 3; this sacrum-nav reads versions 1 to 2\. Upgrade"
    ):
        open_dataset(tiny)


def test_older_format_version_prints_the_migrate_command(tiny: Path) -> None:
    _set_format_version(tiny, 0)
    with pytest.raises(DatasetFormatError, match=f"Migrate it with: sacrum-data migrate {tiny}$"):
        open_dataset(tiny)


def test_malformed_grid_section_is_named(tiny: Path) -> None:
    rewrite_manifest(tiny, lambda m: m["grid"].pop("rows"))
    with pytest.raises(DatasetFormatError, match=r"'grid.rows' is not an integer"):
        open_dataset(tiny)


def test_edited_manifest_is_opened_with_a_warning(tiny: Path, caplog: pytest.LogCaptureFixture) -> None:
    manifest = json.loads((tiny / "dataset.json").read_text())
    manifest["history"][0]["summary"] = "edited by hand"
    (tiny / "dataset.json").write_text(json.dumps(manifest))
    with caplog.at_level(logging.WARNING):
        open_dataset(tiny)
    assert "was edited after it was written" in caplog.text


def test_properties(tiny: Path) -> None:
    dataset = open_dataset(tiny)
    assert dataset.grid_shape == (ROWS, COLS, K)
    assert dataset.grid_shape.frames_per_bin == K
    assert dataset.frame_shape == (HEIGHT, WIDTH)
    assert dataset.subject_ids == ("S01", "S02")
    assert dataset.version == dataset.manifest["dataset_version"]
    assert len(dataset.version) == 64
    assert "S01" in dataset.source_hashes()
    assert repr(dataset).startswith("Dataset(")


def test_tables_load_lazily_and_keep_their_types(tiny: Path) -> None:
    dataset = open_dataset(tiny)
    (tiny / "frames.parquet").unlink()  # never read unless asked for
    assert len(dataset.bins) == 2 * ROWS * COLS
    assert dataset.bins.is_sacrum.dtype == pd.BooleanDtype()
    assert dataset.bins.row.dtype == np.int16
    assert dataset.subjects.sync_offset_ns.dtype == pd.Int64Dtype()
    assert dataset.arrow_table("subjects").schema.equals(TABLES[TableName.SUBJECTS].schema)
    with pytest.raises(DatasetFormatError, match=r"Cannot read '.*frames.parquet'"):
        _ = dataset.frames


def test_table_with_another_schema_is_refused(tiny: Path) -> None:
    import pyarrow.parquet as pq

    pq.write_table(pa.table({"subject_id": ["S01"]}), tiny / "bins.parquet")
    rewrite_manifest(tiny)  # hashes that agree: the schema is what is refused
    with pytest.raises(
        DatasetFormatError, match=r"does not have the bins table's schema: missing column 'row'"
    ):
        _ = open_dataset(tiny).bins


def test_table_written_by_another_tool_is_read(tiny: Path) -> None:
    import pyarrow.parquet as pq

    table = pq.read_table(tiny / "subjects.parquet")
    loose = pa.schema([pa.field(f.name, f.type, nullable=True) for f in reversed(table.schema)])
    pq.write_table(table.select(loose.names).cast(loose), tiny / "subjects.parquet")
    rewrite_manifest(tiny)
    dataset = open_dataset(tiny)
    assert dataset.arrow_table("subjects").schema.equals(TABLES[TableName.SUBJECTS].schema)


def test_unknown_subject(tiny: Path) -> None:
    with pytest.raises(SacrumDataError, match=r"No subject 'S99' in .*; subjects: \['S01', 'S02'\]"):
        open_dataset(tiny).load_frames("S99")


def test_frames_of_another_shape_are_refused(tiny: Path) -> None:
    np.savez(tiny / "frames" / "S01.npz", frames=np.zeros((1, 2, 3, 4, 5), dtype=np.uint8))
    rewrite_manifest(tiny)
    with pytest.raises(DatasetFormatError, match=r"holds uint8 frames of shape \(1, 2, 3, 4, 5\)"):
        open_dataset(tiny).load_frames("S01")


def test_compressed_frames_still_load(tiny: Path) -> None:
    frames = build_grid("S01").frames
    np.savez_compressed(tiny / "frames" / "S01.npz", frames=frames)
    rewrite_manifest(tiny)
    assert read_npz_info(tiny / "frames" / "S01.npz").data_offset is None
    np.testing.assert_array_equal(open_dataset(tiny).load_frames("S01", mmap=True), frames)


def test_npz_header_is_read_without_the_data(tiny: Path) -> None:
    info = read_npz_info(tiny / "frames" / "S02.npz")
    assert info.members == ("frames.npy",)
    assert info.shape == (ROWS, COLS, K, HEIGHT, WIDTH)
    assert info.dtype == np.uint8
    assert info.data_offset is not None
    raw = (tiny / "frames" / "S02.npz").read_bytes()
    size = ROWS * COLS * K * HEIGHT * WIDTH
    stored = np.frombuffer(raw[info.data_offset : info.data_offset + size], dtype=np.uint8)
    np.testing.assert_array_equal(stored.reshape(info.shape), build_grid("S02", seed=1).frames)


def test_not_an_npz(tiny: Path) -> None:
    (tiny / "frames" / "S01.npz").write_bytes(b"not a zip")
    rewrite_manifest(tiny)
    with pytest.raises(DatasetFormatError, match=r"Cannot read '.*S01.npz' as an .npz file"):
        open_dataset(tiny).load_frames("S01")


def test_open_dataset_is_the_package_api() -> None:
    import sacrum_data
    from sacrum_data.dataset import open_dataset

    assert sacrum_data.open_dataset is open_dataset
