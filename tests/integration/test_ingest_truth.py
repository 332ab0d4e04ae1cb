"""Ingest of synthetic recordings, checked against their hidden truth, in every timing mode."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from sacrum_data.cli import app
from sacrum_data.dataset import open_dataset

runner = CliRunner()
FRAME_NS = 1e9 / 30
SLOW_GRABBER_NS = 150_000_000


def _run(*args: str) -> None:
    result = runner.invoke(app, [*args, "--quiet"])
    assert result.exit_code == 0, result.output


@pytest.fixture(scope="module")
def ingested(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """S01 with its timestamps sidecar, S02 without (image motion), S03 with video_start_ns in session.yaml;
    S04 from a ROS1 bag; S05 = S01 with its grabber latency given in session.yaml; S06 = S01 with a
    grabber 150 ms slower (its sidecar's times 150 ms later); S07 = S06 with video_latency_ms 0."""
    base = tmp_path_factory.mktemp("synth")
    _run("synth", str(base / "mcap"), "--subjects", "1", "--preset", "tiny", "--seed", "7", "--jobs", "1")
    _run(
        "synth",
        str(base / "ros1"),
        "--subjects",
        "1",
        "--preset",
        "tiny",
        "--seed",
        "8",
        "--jobs",
        "1",
        "--container",
        "bag",
        "--codec",
        "mpeg4",
    )
    raw = base / "raw"
    (raw / "_truth").mkdir(parents=True)
    sources = {"S01": "mcap", "S02": "mcap", "S03": "mcap", "S04": "ros1", "S05": "mcap", "S06": "mcap"}
    for sid, source in (*sources.items(), ("S07", "mcap")):
        shutil.copytree(base / source / "S01", raw / sid)
        shutil.copytree(base / source / "_truth" / "S01", raw / "_truth" / sid)
    for sid in ("S02", "S03"):
        next((raw / sid).glob("*.timestamps.csv")).unlink()
    start = json.loads((raw / "_truth" / "S03" / "subject.json").read_text())["clock"]["video_start_ns"]
    (raw / "S03" / "session.yaml").write_text(f"video_start_ns: {start}\n")
    latency = json.loads((raw / "_truth" / "S05" / "subject.json").read_text())["clock"]["latency_s"]
    (raw / "S05" / "session.yaml").write_text(f"video_latency_ms: {latency * 1e3}\n")
    for sid in ("S06", "S07"):
        sidecar = next((raw / sid).glob("*.timestamps.csv"))
        stamps = pd.read_csv(sidecar)
        stamps["timestamp_ns"] += SLOW_GRABBER_NS
        stamps.to_csv(sidecar, index=False)
    (raw / "S07" / "session.yaml").write_text("video_latency_ms: 0\n")
    grids = base / "grids"
    _run("ingest", str(raw), "--out", str(grids), "--jobs", "2")
    return raw, grids


def _stored_vs_truth(raw: Path, grids: Path, sid: str) -> tuple[pd.DataFrame, pd.DataFrame]:
    ds = open_dataset(grids)
    stored = ds.frames[ds.frames.subject_id == sid]
    truth = pd.read_parquet(raw / "_truth" / sid / "frames.parquet").set_index("frame_index")
    return stored, truth.loc[stored.source_frame_index.to_numpy()]


@pytest.mark.parametrize("sid", ["S01", "S02", "S03", "S04", "S05", "S06"])
def test_stored_frames_lie_in_their_true_bins(ingested: tuple[Path, Path], sid: str) -> None:
    raw, grids = ingested
    stored, truth = _stored_vs_truth(raw, grids, sid)
    assert len(stored) == 11 * 15 * 5
    same_bin = (truth.sweep.to_numpy() == stored.row.to_numpy()) & (
        truth.col.to_numpy() == stored.col.to_numpy()
    )
    assert same_bin.mean() >= 0.98
    error_mm = np.linalg.norm(
        stored[["x_mm", "y_mm", "z_mm"]].to_numpy() - truth[["x_mm", "y_mm", "z_mm"]].to_numpy(), axis=1
    )
    assert np.median(error_mm) < 3.0


def _time_errors_ns(raw: Path, grids: Path, sid: str) -> float:
    """The median of |stored frame time - when its image was acquired| over a subject's stored frames."""
    stored, truth = _stored_vs_truth(raw, grids, sid)
    return float(np.median(np.abs(stored.timestamp_ns.to_numpy() - truth.acquisition_ns.to_numpy())))


def test_the_latency_given_or_estimated_moves_frames_to_where_they_were_acquired(
    ingested: tuple[Path, Path],
) -> None:
    raw, grids = ingested
    errors = {sid: _time_errors_ns(raw, grids, sid) for sid in ("S01", "S05", "S06", "S07")}
    # S05 is S01 with its latency given: what remains is the scanner's frame period (up to 1 / 30 s).
    # S01 and S06 estimate theirs from the image's motion; S07 keeps the slow grabber's times.
    assert max(errors["S01"], errors["S05"], errors["S06"]) < FRAME_NS, errors
    assert errors["S07"] > SLOW_GRABBER_NS, errors
    subjects = open_dataset(grids).subjects.set_index("subject_id")
    assert "latency-estimated" in list(subjects["flags"]["S06"])
    assert "latency-estimated" not in list(subjects["flags"]["S05"]) + list(subjects["flags"]["S07"])


def test_clock_offsets_match_the_truth(ingested: tuple[Path, Path]) -> None:
    raw, grids = ingested
    subjects = open_dataset(grids).subjects.set_index("subject_id")
    methods, offsets = subjects.sync_method.to_dict(), subjects.sync_offset_ns.to_dict()
    assert methods == {
        "S01": "timestamps-csv",
        "S02": "image-motion",
        "S03": "session-video-start",
        "S04": "timestamps-csv",
        "S05": "timestamps-csv",
        "S06": "timestamps-csv",
        "S07": "timestamps-csv",
    }
    for sid in ("S01", "S02", "S03", "S04", "S06"):
        # The offset is given at the first frame timed inside the first sweep; inspect names it.
        result = runner.invoke(app, ["inspect", str(raw / sid)])
        found = re.search(r"offset (-?\d+\.\d+) s at frame (\d+) ", result.output)
        assert found, result.output
        offset_ns, frame = int(offsets[sid]), int(found[2])
        assert abs(float(found[1]) * 1e9 - offset_ns) < 1e6, sid
        truth = pd.read_parquet(raw / "_truth" / sid / "frames.parquet").set_index("frame_index")
        clock = json.loads((raw / "_truth" / sid / "subject.json").read_text())["clock"]
        # Recorded timestamps and a given start time are capture times, moved back by the latency the
        # image's motion shows; an estimate from image motion aligns what the frames show. Either way
        # the times are when the scanner acquired the images: the capture less the grabber's latency
        # less the time the scanner's image had been on screen when grabbed (half its period on average).
        shown_ns = float(truth.capture_ns.loc[frame])
        shown_ns -= clock["latency_s"] * 1e9 + 0.5e9 / clock["scanner_rate_hz"]
        # synth writes constant-rate video: frame k's presentation time is k / 30 s.
        expected = shown_ns - frame * FRAME_NS
        assert abs(offset_ns - expected) < FRAME_NS, (sid, frame, (offset_ns - expected) * 1e-6)


def test_dataset_validates_and_reingest_skips(ingested: tuple[Path, Path]) -> None:
    raw, grids = ingested
    result = runner.invoke(app, ["validate", str(grids)])
    assert result.exit_code == 0, result.output
    result = runner.invoke(app, ["ingest", str(raw), "--out", str(grids), "--quiet"])
    assert result.exit_code == 0
    assert "unchanged, skipped: S01, S02, S03, S04, S05, S06, S07" in result.output
