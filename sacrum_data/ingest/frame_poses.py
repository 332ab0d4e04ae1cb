"""Probe poses at the frames' times (position linear, orientation SLERP), and the check that the frames
inside the pose recording have them."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sacrum_data import quaternions
from sacrum_data.errors import SyncError
from sacrum_data.records import BoolArray, Float64Array, Int64Array, PoseTrack


def interpolate_poses(
    track: PoseTrack, time_ns: Int64Array, max_gap_ns: int
) -> tuple[Float64Array, Float64Array, BoolArray]:
    """Poses at `time_ns` (N,): position linear, orientation SLERP.

    Returns:
        Positions (N, 3) mm, quaternions (N, 4) x, y, z, w, and whether each time had poses within
        `max_gap_ns` on both sides (False: no pose for that frame; its values are NaN).
    """
    t = track.timestamp_ns
    after = np.searchsorted(t, time_ns, side="left")
    inside = (time_ns >= t[0]) & (time_ns <= t[-1])
    hi = np.clip(after, 1, len(t) - 1)
    gap = t[hi] - t[hi - 1]
    exact = (after < len(t)) & (t[np.clip(after, 0, len(t) - 1)] == time_ns)
    valid = inside & ((gap <= max_gap_ns) | exact)
    rel = (t - t[0]).astype(np.float64)
    query = (time_ns[valid] - t[0]).astype(np.float64)
    position = np.full((len(time_ns), 3), np.nan)
    quat = np.full((len(time_ns), 4), np.nan)
    position[valid] = np.stack([np.interp(query, rel, track.position_mm[:, k]) for k in range(3)], axis=1)
    if valid.any():
        quat[valid] = quaternions.slerp(rel, track.orientation_xyzw, query)
    return position, quat, valid


def check_pose_coverage(
    track: PoseTrack,
    frame_time_ns: Int64Array,
    valid: BoolArray,
    *,
    max_pose_gap_ms: float,
    max_unposed_fraction: float,
    frames: Path,
    poses: Path,
    method: str,
) -> tuple[int, int]:
    """Frames before or after the pose recording are expected; frames inside it without pose are not.

    Args:
        track: the poses.
        frame_time_ns: (N,) the frames' robot-clock times.
        valid: (N,) which frames got a pose (`interpolate_poses`).
        max_pose_gap_ms: the gap `interpolate_poses` allowed (for the message).
        max_unposed_fraction: more frames inside the recording than this fraction without pose: an error.
        frames: the frames' source, poses: the pose recording, method: the clock's (for the messages).

    Returns:
        Frames outside the pose recording, frames inside it without a pose.

    Raises:
        SyncError: no frame inside the pose recording, or too many inside it without pose.
    """
    inside = (frame_time_ns >= track.timestamp_ns[0]) & (frame_time_ns <= track.timestamp_ns[-1])
    if not inside.any():
        raise SyncError(
            f"No frame of '{frames}' falls within the pose recording '{poses}' "
            f"(frames {frame_time_ns[0]}..{frame_time_ns[-1]} ns, poses {track.timestamp_ns[0]}.."
            f"{track.timestamp_ns[-1]} ns, by {method}); check the clock source."
        )
    unposed = int((inside & ~valid).sum())
    if unposed > max_unposed_fraction * inside.sum():
        raise SyncError(
            f"{unposed} of {int(inside.sum())} frames of '{frames}' within the pose recording "
            f"have no pose within {max_pose_gap_ms:.0f} ms (gaps in '{poses}'); "
            "raise --max-pose-gap-ms if the poses are slow."
        )
    return int((~inside).sum()), unposed
