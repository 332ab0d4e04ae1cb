"""The grabber's latency estimated from image motion at the sweeps' edges."""

from __future__ import annotations

import numpy as np
import pytest

from sacrum_data.ingest.clock import SyncMethod, sync_from_timestamps
from sacrum_data.ingest.clock.latency import estimate_latency
from sacrum_data.ingest.sweeps import SweepConfig, find_sweeps
from tests.unit.ingest.clock.test_sync import EPOCH, session_trajectory, simulated_session


def _frame_changes(frames, seed: int) -> np.ndarray:  # type: ignore[no-untyped-def]
    """Each frame's change from the one before, as decode measures it: large where the probe sweeping
    moved between the two images' acquisitions, speckle noise elsewhere, 0 for a repeated image."""
    shown = session_trajectory(seed).sample(frames.acquisition_s)
    swept = np.abs(np.diff(shown.y_mm, prepend=shown.y_mm[0])) * shown.in_sweep_motion
    moved = swept > 0.05
    change = np.where(moved, 1.0, 0.05) + np.random.default_rng(seed).normal(0, 0.05, len(moved))
    change[frames.is_duplicate] = 0.0
    return change


@pytest.mark.parametrize(("seed", "slower_ms"), [(0, 0), (1, 0), (2, 0), (3, 0), (0, 300), (1, -250)])
def test_the_latency_of_recorded_times_is_found_where_the_image_starts_and_stops_changing(
    seed: int, slower_ms: int
) -> None:
    """`slower_ms`: the grabber's stamps later still (or earlier: a grabber's clock behind the robot's)."""
    track, frames, _, _ = simulated_session(seed)
    layout = find_sweeps(track, SweepConfig())
    pts = np.round(np.arange(len(frames.capture_s)) / 30 * 1e9).astype(np.int64)
    stamps = EPOCH + np.round(frames.timestamp_s * 1e9).astype(np.int64) + slower_ms * 10**6
    recorded = sync_from_timestamps(pts, stamps, SyncMethod.TIMESTAMPS, layout)
    estimate = estimate_latency(recorded, _frame_changes(frames, seed), layout)
    # What a frame's time is late by: the grabber's latency plus the age of the scanner's image it shows.
    late_ms = np.median(frames.timestamp_s - frames.acquisition_s) * 1e3 + slower_ms
    assert estimate.latency_ms is not None, estimate.note
    assert abs(late_ms) > 50
    assert abs(estimate.latency_ms - late_ms) < 15, (estimate.latency_ms, late_ms)
    assert estimate.n_edges >= 2 * 6
    assert f"frames acquired {estimate.latency_ms:.0f} +-" in estimate.note


def test_no_latency_is_estimated_from_motion_that_does_not_follow_the_sweeps() -> None:
    track, frames, _, motion = simulated_session(0)
    layout = find_sweeps(track, SweepConfig())
    pts = np.round(np.arange(len(motion)) / 30 * 1e9).astype(np.int64)
    stamps = EPOCH + np.round(frames.timestamp_s * 1e9).astype(np.int64)
    recorded = sync_from_timestamps(pts, stamps, SyncMethod.TIMESTAMPS, layout)
    noise = np.random.default_rng(5).random(len(motion))
    estimate = estimate_latency(recorded, noise, layout)
    assert estimate.latency_ms is None
    assert estimate.note.startswith("latency not estimated")
    still = estimate_latency(recorded, np.zeros(len(motion)), layout)
    assert still.latency_ms is None
    assert still.n_edges == 0


def test_times_stamped_when_the_images_were_formed_are_kept() -> None:
    track, frames, _, _ = simulated_session(2)
    layout = find_sweeps(track, SweepConfig())
    pts = np.round(np.arange(len(frames.capture_s)) / 30 * 1e9).astype(np.int64)
    stamps = EPOCH + np.round(frames.acquisition_s * 1e9).astype(np.int64)
    recorded = sync_from_timestamps(pts, stamps, SyncMethod.TIMESTAMPS, layout)
    estimate = estimate_latency(recorded, _frame_changes(frames, 2), layout)
    assert estimate.latency_ms is None
    assert estimate.note.startswith("no latency taken out"), estimate.note
    assert "within half a frame of none" in estimate.note
