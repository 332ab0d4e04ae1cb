"""Clock alignment and pose interpolation."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sacrum_data.errors import SyncError
from sacrum_data.ingest.clock import (
    SyncConfig,
    SyncMethod,
    clock_offset,
    sync_from_motion,
    sync_from_start,
    sync_from_timestamps,
)
from sacrum_data.ingest.frame_poses import interpolate_poses
from sacrum_data.ingest.sweeps import Sweep, SweepConfig, SweepLayout, find_sweeps
from sacrum_data.records import PoseCandidate, PoseKind, PoseTrack
from sacrum_data.synth.grabber import draw_grabber_clock, simulate_grabber
from sacrum_data.synth.presets import get_preset
from sacrum_data.synth.robot import draw_robot_setup, probe_poses_in_base
from sacrum_data.synth.trajectory import build_trajectory, draw_sweep_plan

SOURCE = PoseCandidate("/pose", "geometry_msgs/msg/PoseStamped", PoseKind.MESSAGE, 0, 100.0, True)
EPOCH = 1_700_000_000 * 10**9


def _flat(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    return np.zeros_like(x)


def simulated_session(seed: int, **changes: object):  # type: ignore[no-untyped-def]
    preset = dataclasses.replace(get_preset("paper"), **changes)  # type: ignore[arg-type]
    rng = np.random.default_rng(seed)
    trajectory = build_trajectory(draw_sweep_plan(rng, preset), preset)
    setup = draw_robot_setup(rng, preset, 11)
    t = np.arange(0.0, trajectory.duration_s, 1 / 250.0)
    position, quat = probe_poses_in_base(t, trajectory.sample(t), setup, _flat)
    stamps = EPOCH + np.round(t * 1e9).astype(np.int64)
    track = PoseTrack(stamps, stamps, position, quat, SOURCE)
    clock = draw_grabber_clock(rng, preset, trajectory.duration_s)
    frames = simulate_grabber(rng, clock, preset)
    shown = trajectory.sample(frames.acquisition_s)
    motion = np.where(shown.in_sweep_motion, 1.0, 0.05) + rng.normal(0, 0.05, len(frames.capture_s))
    motion[frames.is_duplicate] = 0.0
    return track, frames, clock, motion


@pytest.mark.parametrize("seed", range(4))
def test_motion_sync_recovers_the_offset_within_a_frame(seed: int) -> None:
    track, frames, _, motion = simulated_session(seed)
    layout = find_sweeps(track, SweepConfig())
    pts = np.round(np.arange(len(frames.capture_s)) / 30 * 1e9).astype(np.int64)
    result = sync_from_motion(pts, motion, layout, SyncConfig())
    assert result.method == SyncMethod.IMAGE_MOTION
    shown_ns = EPOCH + np.round(frames.acquisition_s * 1e9).astype(np.int64)
    sweeping = np.zeros(len(shown_ns), dtype=bool)
    for sweep in layout.sweeps:
        sweeping |= (shown_ns >= sweep.start_ns) & (shown_ns <= sweep.end_ns)
    error_ms = np.abs(result.frame_time_ns - shown_ns)[sweeping] * 1e-6
    # A frame shows the scanner's latest image, up to 1 / 20 Hz old, and CFR video hides drops: what
    # remains is well under a bin (about 12 mm at 20 mm/s is 600 ms).
    assert np.median(error_ms) < 1000 / 30
    assert np.percentile(error_ms, 98) < 200
    assert result.confidence > 0.7


def _image_slide(frames, shown, layout, seed: int) -> np.ndarray:  # type: ignore[no-untyped-def]
    """In-plane shifts as decode measures them: the image slides with the probe while it touches the skin
    (1.4 px per mm along the sweeps), jumps when it lands, and stands still in the air."""
    rng = np.random.default_rng(seed)
    along = shown.y_mm * 1.4
    shift = np.where(shown.contact > 0.99, np.diff(along, prepend=along[0]), 0.0)
    shift += rng.normal(0, 0.05, len(shift))
    landing = np.flatnonzero(np.diff((shown.contact > 0.5).astype(int)) == 1) + 1
    shift[landing] = 6.0
    shift[frames.is_duplicate] = 0.0
    return shift


@pytest.mark.parametrize("seed", range(4))
def test_motion_sync_pinned_where_the_image_slides_with_the_probe_is_within_a_frame(seed: int) -> None:
    track, frames, _, motion = simulated_session(seed)
    layout = find_sweeps(track, SweepConfig())
    pts = np.round(np.arange(len(frames.capture_s)) / 30 * 1e9).astype(np.int64)
    shown = session_trajectory(seed).sample(frames.acquisition_s)
    shift = _image_slide(frames, shown, layout, seed)
    result = sync_from_motion(pts, motion, layout, SyncConfig(), shift, track)
    assert any("where the image's slide matches the probe's travel" in note for note in result.notes)
    shown_ns = EPOCH + np.round(frames.acquisition_s * 1e9).astype(np.int64)
    for sweep in layout.sweeps:
        inside = (shown_ns >= sweep.start_ns) & (shown_ns <= sweep.end_ns)
        # Each frame shows the scanner's latest image: up to one scanner period old, half on average.
        error_ms = (result.frame_time_ns - shown_ns)[inside] * 1e-6
        assert abs(np.median(error_ms)) < 1000 / 30, (sweep.row, np.median(error_ms))


def session_trajectory(seed: int):  # type: ignore[no-untyped-def]
    preset = get_preset("paper")
    return build_trajectory(draw_sweep_plan(np.random.default_rng(seed), preset), preset)


def test_motion_sync_refuses_a_video_that_does_not_match() -> None:
    track, _, _, motion = simulated_session(0)
    layout = find_sweeps(track, SweepConfig())
    pts = np.round(np.arange(len(motion)) / 30 * 1e9).astype(np.int64)
    noise = np.random.default_rng(5).random(len(motion))
    with pytest.raises(SyncError, match="Could not time the video from image motion"):
        sync_from_motion(pts, noise, layout, SyncConfig())


def _one_sweep(start_ns: int, end_ns: int) -> SweepLayout:
    path = np.array([0.0, 100.0])
    sweep = Sweep(0, start_ns, end_ns, 0.0, 100.0, False, path, path, np.zeros((2, 3)))
    axes = np.eye(3)
    return SweepLayout((sweep,), axes[0], axes[1], axes[2], 1.0)


def test_timestamps_and_start() -> None:
    pts = np.arange(100, dtype=np.int64) * 33_333_333
    stamps = pts + 5 * 10**9 + np.random.default_rng(0).integers(-1000, 1000, 100)
    layout = _one_sweep(5 * 10**9 + 1_000_000_000, 5 * 10**9 + 2_000_000_000)
    result = sync_from_timestamps(pts, stamps, SyncMethod.TIMESTAMPS, layout)
    assert result.offset_ns == pytest.approx(5 * 10**9, abs=1000)
    assert result.offset_frame == 30
    assert result.residual_ms < 0.01
    assert np.array_equal(result.frame_time_ns, stamps)
    start = sync_from_start(pts + 1000, 7, _one_sweep(0, 10**9))
    assert np.array_equal(start.frame_time_ns, pts + 7)
    assert start.offset_ns == 7 - 1000
    with pytest.raises(SyncError, match="99 timestamps for 100 video frames"):
        sync_from_timestamps(pts, stamps[:99], SyncMethod.TIMESTAMPS, layout)


def test_the_offset_is_given_at_the_first_frame_of_the_first_sweep() -> None:
    # Three frames dropped at frame 10, before the sweep: the offsets of the frames after them, the ones
    # that go into bins, are three frames later than the video's first frame's.
    period = 33_333_333
    pts = np.arange(100, dtype=np.int64) * period
    frame_time = pts + np.where(np.arange(100) >= 10, 3 * period, 0)
    assert clock_offset(pts, frame_time, _one_sweep(50 * period, 90 * period)) == (47, 3 * period)
    assert clock_offset(pts, frame_time, _one_sweep(200 * period, 300 * period)) == (0, 0)


def test_interpolation_is_linear_and_slerp_and_drops_frames_in_gaps() -> None:
    t = np.array([0, 10, 20, 500, 510], dtype=np.int64) * 10**6
    position = np.array([[0, 0, 0], [10, 0, 0], [20, 0, 0], [20, 0, 0], [20, 0, 0]], dtype=np.float64)
    rot = Rotation.from_euler("z", np.array([0, 90, 180, 180, 180])[:, None], degrees=True)
    track = PoseTrack(t, t, position, rot.as_quat(), SOURCE)
    query = np.array([5, 15, 100, 505, 600, -1], dtype=np.int64) * 10**6
    pos, quat, valid = interpolate_poses(track, query, max_gap_ns=100 * 10**6)
    assert valid.tolist() == [True, True, False, True, False, False]
    assert pos[0] == pytest.approx([5, 0, 0])
    angle = Rotation.from_quat(quat[1]).as_euler("xyz", degrees=True)[2]
    assert angle == pytest.approx(135.0)
    assert np.isnan(pos[2]).all()


def test_bursts_of_dropped_frames_are_found_from_image_shifts() -> None:
    from sacrum_data.ingest.clock import restore_dropped_frames

    rng = np.random.default_rng(0)
    period = 33_333_333
    pts = np.arange(600, dtype=np.int64) * period
    shift = np.concatenate([np.zeros(100), np.full(400, 0.5), np.zeros(100)]) + rng.normal(0, 0.03, 600)
    shift[100] = 4.0  # the probe lands: a jump where the image did not slide steadily before
    restored, found = restore_dropped_frames(pts, shift)
    assert found == 0
    assert np.array_equal(restored, pts)
    shift[300] = 0.5 * 13  # 12 frames lost between frames 299 and 300
    restored, found = restore_dropped_frames(pts, shift)
    assert found == 12
    assert np.array_equal(restored[:300], pts[:300])
    assert np.array_equal(restored[300:], pts[300:] + 12 * period)
