"""The import of the published layout: labels, frames, positions, the subjects table, re-imports."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from sacrum_data.dataset import open_dataset, validate_dataset
from sacrum_data.legacy.importer import LegacyImportConfig, import_legacy
from tests.published_layout import (
    COLS,
    PNG_HW,
    ROWS,
    VARIANTS,
    K,
    bin_numbers,
    frame_image,
    frame_position,
    frame_rotation,
    write_published,
)
from tests.unit.legacy.reading import goal_set, subject_bins, subject_frame_rows


def test_import_labels(imported: Path) -> None:
    for v in VARIANTS:
        bins = subject_bins(imported, v.name)
        assert goal_set(bins) == (None if v.goals is None else set(v.goals))
        if v.goals is not None:
            assert (bins.label_source == "legacy").all()
            assert bins.label_annotator.isna().all()
        else:
            assert bins.label_source.isna().all()


def test_import_takes_no_frame_from_past_a_bin_edge(imported: Path) -> None:
    """The published files do not say where bin edges lay: format 2's flag columns hold 0 and 0.0."""
    dataset = open_dataset(imported)
    assert dataset.format_version == 2
    assert (dataset.bins.frames_outside == 0).all()
    assert (dataset.bins.outside_mm == 0.0).all()
    assert "frames-past-edge" not in {f for flags in dataset.subjects["flags"] for f in flags}


def test_import_frames_bit_exact(imported: Path) -> None:
    numbers = bin_numbers()
    dataset = open_dataset(imported)
    for v in VARIANTS:
        frames = dataset.load_frames(v.name)
        assert frames.shape == (ROWS, COLS, K, *PNG_HW)
        for r, c, s in [(0, 0, 0), (5, 3, 4), (10, 14, 2), (7, 9, 1)]:
            np.testing.assert_array_equal(frames[r, c, s], frame_image(int(numbers[r, c, s])))


def test_import_positions_rotations_and_times(imported: Path) -> None:
    numbers = bin_numbers().reshape(-1)
    for v in VARIANTS:
        rows = subject_frame_rows(imported, v.name)
        assert rows.source_frame_index.tolist() == numbers.tolist()
        assert rows.timestamp_ns.tolist() == [n * 1_000_000_000 // 30 for n in numbers]
        xyz = rows[["x_mm", "y_mm", "z_mm"]].to_numpy()
        quat = rows[["qx", "qy", "qz", "qw"]].to_numpy()
        if v.csv == "none":
            assert (xyz == 0).all()
        else:
            np.testing.assert_array_equal(xyz, [frame_position(int(n)) for n in numbers])
        if v.csv == "full":
            expected = Rotation.from_matrix([frame_rotation(int(n)) for n in numbers]).as_quat(canonical=True)
            np.testing.assert_allclose(quat, expected, atol=1e-12)
        else:
            np.testing.assert_array_equal(quat, np.tile([0, 0, 0, 1.0], (len(numbers), 1)))
        assert (rows.sweep_index == rows.row).all()
        assert (rows.along_sweep_mm >= 0).all()


def test_import_subjects_table_and_manifest(imported: Path, published: Path) -> None:
    dataset = open_dataset(imported)
    assert validate_dataset(imported) == []
    assert dataset.subject_ids == tuple(v.name for v in VARIANTS)
    subjects = dataset.subjects.set_index("subject_id")
    flags = {sid: list(flag) for sid, flag in subjects["flags"].items()}
    assert flags == {
        "Subject01": ["legacy"],
        "Subject02": ["legacy", "legacy-no-rotation"],
        "Subject03": ["legacy", "legacy-no-positions", "legacy-no-rotation"],
    }
    n_pngs = len(list((published / "Sacrum_Subject01" / "sacrum_sweep_frames").glob("*.png")))
    assert (subjects.n_video_frames == n_pngs).all()
    assert subjects.loc["Subject01", "n_posed_frames"] == n_pngs
    assert subjects.loc["Subject03", "n_posed_frames"] == 0
    assert (subjects.n_sweeps == ROWS).all()
    assert (subjects.source == "legacy").all()
    assert (subjects.sync_method == "legacy").all()
    assert subjects.crop.isna().all()
    assert subjects.sync_offset_ns.isna().all()
    assert dataset.history[-1].action == "import-legacy"
    assert "caudal" in dataset.manifest["conventions"]["col"]
    provenance = dataset.manifest["provenance"]["Subject02"]
    paths = [s["path"] for s in provenance["sources"]]
    assert paths == [
        "Patient_files/Subject02.txt",
        "Sacrum_Subject02/sacrum_sweep_data.csv",
        "Sacrum_Subject02/sacrum_sweep_frames/",
    ]
    assert provenance["parameters"]["headers"] == {"col_len": "350", "sweeps": "11", "operator": "René"}
    assert provenance["parameters"]["frame_folder"] == "Sacrum_Subject02/sacrum_sweep_frames"


def test_import_resizes_to_the_frame_size(published: Path, tmp_path: Path) -> None:
    variant = (VARIANTS[0],)
    root = tmp_path / "one"
    write_published(root, variant)
    import_legacy(root, tmp_path / "grids", LegacyImportConfig(frame_size_hw=(15, 20)))
    frames = open_dataset(tmp_path / "grids").load_frames("Subject01")
    assert frames.shape == (ROWS, COLS, K, 15, 20)
    expected = cv2.resize(frame_image(int(bin_numbers()[2, 3, 1])), (20, 15), interpolation=cv2.INTER_AREA)
    np.testing.assert_array_equal(frames[2, 3, 1], expected)


def test_reimport_skips_unchanged_and_takes_edited_goals(published: Path, tmp_path: Path) -> None:
    root = tmp_path / "published"
    write_published(root, (VARIANTS[0], VARIANTS[2]))
    grids = tmp_path / "grids"
    first = import_legacy(root, grids, LegacyImportConfig(frame_size_hw=PNG_HW))
    again = import_legacy(root, grids)
    assert again.version is None
    assert again.skipped == ("Subject01", "Subject03")
    patient = root / "Patient_files" / "Subject03.txt"
    patient.write_text(patient.read_text().replace("goal_bins: 4,7", "goal_bins:4,7;4,8"))
    changed = import_legacy(root, grids)
    assert changed.skipped == ("Subject01",)
    assert changed.version != first.version
    assert goal_set(subject_bins(grids, "Subject03")) == {(4, 7), (4, 8)}
    forced = import_legacy(root, grids, LegacyImportConfig(force=True))
    assert [r.subject_id for r in forced.reports] == ["Subject01", "Subject03"]
