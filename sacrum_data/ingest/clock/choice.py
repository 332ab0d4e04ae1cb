"""Which clock a subject gets: recorded frame times when the recording has them (sidecar, bag stamps,
PNG table, PLUS sequence, a start time in session.yaml), else the image-motion estimate; then a known
latency."""

from __future__ import annotations

import numpy as np

from sacrum_data.errors import SyncError
from sacrum_data.ingest.clock.motion import sync_from_motion
from sacrum_data.ingest.clock.recorded import apply_latency, sync_from_start, sync_from_timestamps
from sacrum_data.ingest.clock.result import SyncConfig, SyncMethod, SyncResult
from sacrum_data.ingest.decode import DecodedFrames
from sacrum_data.ingest.discover import FrameSourceKind, SubjectInputs
from sacrum_data.ingest.settings import SubjectSettings
from sacrum_data.ingest.sweeps import SweepLayout
from sacrum_data.records import Int64Array, PoseTrack
from sacrum_data.sources.frame_tables import read_frame_timestamps


def clock_is_estimated(inputs: SubjectInputs) -> bool:
    """Whether the frames' clock must be estimated from image motion (nothing recorded or given)."""
    recorded = inputs.timestamps is not None or inputs.frame_kind != FrameSourceKind.VIDEO
    return not recorded and inputs.session.video_start_ns is None


def recorded_frame_times(
    inputs: SubjectInputs, settings: SubjectSettings, stamps: Int64Array | None
) -> Int64Array | None:
    """The frames' robot-clock times where they are known before a frame is decoded: a timestamps
    sidecar's (`stamps`, read already), less a known latency, as `time_frames` gives them; else None."""
    if inputs.timestamps is None or stamps is None:
        return None
    times = stamps.astype(np.int64)
    latency_ms = settings.video_latency_ms
    return times - round(latency_ms * 1e6) if latency_ms else times


def time_frames(
    inputs: SubjectInputs,
    decoded: DecodedFrames,
    layout: SweepLayout,
    settings: SubjectSettings,
    stamps: Int64Array | None = None,
    track: PoseTrack | None = None,
) -> SyncResult:
    """Frame times on the robot clock, by the best method the recording allows (`stamps`: the sidecar's,
    when read already; `track`: the poses, which pin an image-motion estimate at the sweeps' edges).

    Recorded times are capture times; a known grabber latency moves them back to when the images were
    acquired. An image-motion estimate aligns what the frames show already.

    Raises:
        SyncError: the sidecar does not fit the video, or image motion cannot time it.
    """
    sync = _clock(inputs, decoded, layout, settings, stamps, track)
    latency_ms = settings.video_latency_ms
    if not latency_ms or sync.method == SyncMethod.IMAGE_MOTION:
        return sync
    return apply_latency(sync, decoded.pts_ns, latency_ms, layout)


def _clock(
    inputs: SubjectInputs,
    decoded: DecodedFrames,
    layout: SweepLayout,
    settings: SubjectSettings,
    stamps: Int64Array | None,
    track: PoseTrack | None,
) -> SyncResult:
    pts = decoded.pts_ns
    if inputs.timestamps is not None:
        stamps = read_frame_timestamps(inputs.timestamps) if stamps is None else stamps
        if len(stamps) != len(pts):
            raise SyncError(
                f"'{inputs.timestamps}' has {len(stamps)} timestamps but '{inputs.frames.name}' decodes "
                f"to {len(pts)} frames; regenerate the sidecar or remove it to estimate the clock."
            )
        return sync_from_timestamps(pts, stamps, SyncMethod.TIMESTAMPS, layout)
    if inputs.frame_kind == FrameSourceKind.BAG:
        return sync_from_timestamps(pts, pts, SyncMethod.BAG_FRAMES, layout)
    if inputs.frame_kind == FrameSourceKind.PLUS:
        return sync_from_timestamps(pts, pts, SyncMethod.PLUS_SEQUENCE, layout)
    if inputs.frame_kind == FrameSourceKind.PNG:
        return sync_from_timestamps(pts, pts, SyncMethod.TIMESTAMPS, layout)
    if settings.video_start_ns is not None:
        return sync_from_start(pts, settings.video_start_ns, layout)
    motion_config = SyncConfig(accept_low_confidence=settings.config.accept_sync)
    try:
        return sync_from_motion(pts, decoded.motion, layout, motion_config, decoded.shift_px, track)
    except SyncError as error:
        raise SyncError(f"'{inputs.frames}': {error}") from error
