"""ingest_subject on one tiny synthetic subject: its grid, its report, and its frames against the truth."""

from __future__ import annotations

import logging
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from sacrum_data.errors import RecordingError
from sacrum_data.ingest import pipeline
from sacrum_data.ingest.decode import DecodedFrames, decode_frames
from sacrum_data.ingest.pipeline import SubjectOutcome, ingest_subject
from sacrum_data.ingest.settings import IngestConfig
from sacrum_data.synth.cohort import synthesize_cohort
from sacrum_data.synth.presets import get_preset
from sacrum_data.synth.screen import IMAGE_BOX_PX
from sacrum_data.synth.subject import SynthOptions

ROWS, COLS, K = 11, 15, 5
SMALL_HW = (34, 32)
BIN_COLUMNS = [
    "row",
    "col",
    "center_x_mm",
    "center_y_mm",
    "center_z_mm",
    "n_candidates",
    "repeated",
    "frames_outside",
    "outside_mm",
]
FRAME_COLUMNS = [
    "row",
    "col",
    "slot",
    "source_frame_index",
    "timestamp_ns",
    "x_mm",
    "y_mm",
    "z_mm",
    "qx",
    "qy",
    "qz",
    "qw",
    "sweep_index",
    "along_sweep_mm",
    "distance_to_center_mm",
]


@dataclass(frozen=True)
class Subject:
    """The synthetic subject S01 (video, timestamps sidecar, rosbag2 MCAP folder) and its hidden truth."""

    folder: Path
    truth: pd.DataFrame
    """One row per video frame (`_truth/S01/frames.parquet`), indexed by frame_index."""


@pytest.fixture(scope="module")
def subject(tmp_path_factory: pytest.TempPathFactory) -> Subject:
    out = tmp_path_factory.mktemp("synth") / "raw"
    # What `sacrum-data synth OUT --preset tiny --subjects 1 --seed 7` writes (mcap, h264), in process.
    synthesize_cohort(out, 1, 7, SynthOptions(get_preset("tiny")), jobs=1)
    truth = pd.read_parquet(out / "_truth" / "S01" / "frames.parquet").set_index("frame_index")
    return Subject(out / "S01", truth)


@pytest.fixture(scope="module")
def recorded(subject: Subject) -> SubjectOutcome:
    """S01 as synthesised, at the default stored size: its clock from the timestamps sidecar."""
    return ingest_subject(subject.folder, IngestConfig())


@pytest.fixture(scope="module")
def estimated(subject: Subject, tmp_path_factory: pytest.TempPathFactory) -> SubjectOutcome:
    """A copy of S01 without its sidecar: the clock is estimated from image motion."""
    folder = tmp_path_factory.mktemp("no_sidecar") / "S01"
    shutil.copytree(subject.folder, folder)
    (sidecar,) = folder.glob("*.timestamps.csv")
    sidecar.unlink()
    return ingest_subject(folder, IngestConfig(frame_size_hw=SMALL_HW))


def truth_of(subject: Subject, outcome: SubjectOutcome) -> pd.DataFrame:
    return subject.truth.loc[outcome.grid.frame_rows.source_frame_index.to_numpy()]


def test_the_grid_holds_five_frames_per_bin_at_the_default_size(recorded: SubjectOutcome) -> None:
    grid = recorded.grid
    assert grid.subject_id == "S01"
    assert grid.frames.shape == (ROWS, COLS, K, 272, 258)
    assert grid.frames.dtype == np.uint8
    # Speckle in every stored frame: none is blank or a constant fill.
    flat = grid.frames.reshape(ROWS * COLS * K, -1)
    assert (flat.max(axis=1) - flat.min(axis=1)).min() > 50


def test_bins_table_has_one_row_per_bin(recorded: SubjectOutcome) -> None:
    bins = recorded.grid.bins
    assert bins.columns.tolist() == BIN_COLUMNS
    assert len(bins) == ROWS * COLS
    assert list(zip(bins.row, bins.col, strict=True)) == [(r, c) for r in range(ROWS) for c in range(COLS)]
    assert (bins.n_candidates >= K).all()
    assert not bins.repeated.any()


def test_frame_rows_have_one_row_per_stored_frame(recorded: SubjectOutcome, subject: Subject) -> None:
    rows = recorded.grid.frame_rows
    assert rows.columns.tolist() == FRAME_COLUMNS
    assert len(rows) == ROWS * COLS * K
    assert list(zip(rows.row, rows.col, rows.slot, strict=True)) == [
        (r, c, s) for r in range(ROWS) for c in range(COLS) for s in range(K)
    ]
    index = rows.source_frame_index.to_numpy()
    assert index.min() >= 0
    assert index.max() < len(subject.truth)
    # Five distinct frames per bin, in order along the sweep, each stored once in the whole grid.
    assert len(np.unique(index)) == len(index)
    np.testing.assert_array_equal(rows.sweep_index, rows.row)
    along = rows.along_sweep_mm.to_numpy().reshape(ROWS, COLS, K)
    assert np.all(np.diff(along, axis=2) >= 0)
    assert np.all(np.diff(along.mean(axis=2), axis=1) > 0)
    assert (rows.distance_to_center_mm >= 0).all()
    quat = rows[["qx", "qy", "qz", "qw"]].to_numpy()
    np.testing.assert_allclose(np.linalg.norm(quat, axis=1), 1.0, atol=1e-6)


def test_the_report_says_what_was_done(recorded: SubjectOutcome, subject: Subject) -> None:
    report, summary = recorded.report, recorded.grid.subject
    assert report.subject_id == "S01"
    assert report.sync.method == "timestamps-csv"
    assert report.sync.confidence == 1.0
    assert report.n_sweeps == ROWS
    assert report.repeated_bins == 0
    assert report.n_video_frames == len(subject.truth)
    assert report.n_posed_frames + report.n_outside_poses + report.n_unposed_inside == report.n_video_frames
    assert report.n_posed_frames > 0.9 * report.n_video_frames
    assert (report.crop, report.crop_detected) == (list(IMAGE_BOX_PX), True)
    assert summary["sync_method"] == "timestamps-csv"
    # The sidecar's times were moved back by the grabber's latency, as the image's motion puts it.
    assert summary["flags"] == ["latency-estimated"]
    assert report.sync.latency_estimated
    late_ms = np.median(subject.truth.capture_ns - subject.truth.acquisition_ns) * 1e-6
    assert abs(report.sync.latency_ms - late_ms) < 1000 / 30, (report.sync.latency_ms, late_ms)
    assert summary["n_video_frames"] == report.n_video_frames
    assert recorded.grid.parameters["frame_size_hw"] == (272, 258)
    assert sorted(s.path.rsplit(".", 1)[-1] for s in recorded.grid.sources) == ["csv", "mcap", "mp4", "yaml"]


def test_chosen_frames_whose_images_were_not_kept_are_decoded_again(
    recorded: SubjectOutcome,
    subject: Subject,
    monkeypatch: pytest.MonkeyPatch,
    caplog: pytest.LogCaptureFixture,
) -> None:
    # The decode keeps the images of frames on sweeps by the times known before it: here times far past
    # the poses, so that it keeps none. A wrong guess costs a second pass, never a frame.
    def far_off(*args: object) -> np.ndarray:
        times: np.ndarray = np.asarray(args[2]) + 10**12
        return times

    monkeypatch.setattr(pipeline, "recorded_frame_times", far_off)
    with caplog.at_level(logging.INFO, logger=pipeline.__name__):
        again = ingest_subject(subject.folder, IngestConfig())
    assert f"{ROWS * COLS * K} chosen frames were not kept" in caplog.text
    np.testing.assert_array_equal(again.grid.frames, recorded.grid.frames)
    np.testing.assert_array_equal(again.grid.frame_rows, recorded.grid.frame_rows)


@pytest.mark.parametrize("latency_ms", [None, 0.0])
def test_with_known_times_the_decode_keeps_each_bins_nearest_frames(
    recorded: SubjectOutcome, subject: Subject, monkeypatch: pytest.MonkeyPatch, latency_ms: float | None
) -> None:
    kept: list[int] = []

    def counting(*args: Any, **kwargs: Any) -> DecodedFrames:
        decoded = decode_frames(*args, **kwargs)
        kept.append(int(decoded.images.holds(np.arange(len(decoded.images))).sum()))
        return decoded

    monkeypatch.setattr(pipeline, "decode_frames", counting)
    again = ingest_subject(subject.folder, IngestConfig(video_latency_ms=latency_ms))
    if latency_ms is None:
        np.testing.assert_array_equal(again.grid.frames, recorded.grid.frames)
    (n_kept,) = kept  # one pass: every chosen frame was kept
    chosen = again.grid.frame_rows.source_frame_index.nunique()
    # Every frame on a sweep: 2,033 of this subject's 3,305 posed frames. With the latency given, each
    # bin's 10 nearest (1,650); with it still to be estimated, its 15 nearest around a typical latency.
    margin = pipeline.KEEP_MARGIN if latency_ms is not None else pipeline.LATENCY_KEEP_MARGIN
    assert chosen <= n_kept <= margin * ROWS * COLS * K


def test_every_stored_frame_lies_in_its_true_bin(recorded: SubjectOutcome, subject: Subject) -> None:
    rows, truth = recorded.grid.frame_rows, truth_of(subject, recorded)
    np.testing.assert_array_equal(truth.sweep.to_numpy(), rows.row.to_numpy())
    np.testing.assert_array_equal(truth.col.to_numpy(), rows.col.to_numpy())
    assert not truth.is_duplicate.any()
    xyz = ["x_mm", "y_mm", "z_mm"]
    error_mm = np.linalg.norm(rows[xyz].to_numpy() - truth[xyz].to_numpy(), axis=1)
    assert np.median(error_mm) < 2.0


def test_without_sidecar_the_clock_is_estimated_from_image_motion(
    estimated: SubjectOutcome, subject: Subject
) -> None:
    grid, report = estimated.grid, estimated.report
    assert report.sync.method == "image-motion"
    assert grid.subject["sync_method"] == "image-motion"
    assert "clock-estimated" in grid.subject["flags"]
    assert grid.frames.shape == (ROWS, COLS, K, *SMALL_HW)
    assert sorted(s.path.rsplit(".", 1)[-1] for s in grid.sources) == ["mcap", "mp4", "yaml"]
    rows, truth = grid.frame_rows, truth_of(subject, estimated)
    # An estimated clock may misplace a frame by a column at a segment's edge, never onto another sweep.
    np.testing.assert_array_equal(truth.sweep.to_numpy(), rows.row.to_numpy())
    off_by = np.abs(truth.col.to_numpy() - rows.col.to_numpy())
    assert off_by.max() <= 1
    assert (off_by == 0).mean() >= 0.98


def test_holding_kept_frames_as_cut_out_changes_no_stored_byte(
    estimated: SubjectOutcome, subject: Subject, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # From image motion the decode keeps every frame where the image slides; `estimated` held them
    # (the default budget of one worker), this one resizes each as it is kept.
    held: list[int] = []

    def counting(*args: Any, **kwargs: Any) -> DecodedFrames:
        decoded = decode_frames(*args, **kwargs)
        held.append(kwargs["held_bytes"])
        return decoded

    folder = tmp_path / "S01"
    shutil.copytree(subject.folder, folder)
    (sidecar,) = folder.glob("*.timestamps.csv")
    sidecar.unlink()
    monkeypatch.setattr(pipeline, "decode_frames", counting)
    resized = ingest_subject(folder, IngestConfig(frame_size_hw=SMALL_HW), held_bytes=0)
    assert held == [0]
    np.testing.assert_array_equal(resized.grid.frames, estimated.grid.frames)
    pd.testing.assert_frame_equal(resized.grid.frame_rows, estimated.grid.frame_rows)
    pd.testing.assert_frame_equal(resized.grid.bins, estimated.grid.bins)


@pytest.mark.parametrize(("jobs", "subjects", "expected"), [(1, 2, "all"), (2, 1, "all"), (2, 2, 0)])
def test_only_an_ingest_with_one_worker_holds_kept_frames(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, jobs: int, subjects: int, expected: object
) -> None:
    raw = tmp_path / "raw"
    for i in range(subjects):
        (raw / f"S0{i + 1}").mkdir(parents=True)
    budgets: list[int] = []

    def hashed(folders: list[Path], *args: object) -> tuple[dict[Path, None], dict[str, str]]:
        return dict.fromkeys(folders), {}

    def run(task: Any, items: list[Any], *args: object, **kwargs: object) -> list[object]:
        budgets.append(task.held_bytes)
        return [RecordingError("not ingested here")] * len(items)

    monkeypatch.setattr(pipeline, "_hash_subjects", hashed)
    monkeypatch.setattr(pipeline, "run_each", run)
    pipeline.ingest_raw(raw, tmp_path / "grids", IngestConfig(), jobs=jobs)
    assert budgets == [pipeline.HELD_FRAMES_BYTES if expected == "all" else 0]
