"""Which clock a subject gets: recorded frame times when the recording has them (sidecar, bag stamps,
PNG table, PLUS sequence, a start time in session.yaml), else the image-motion estimate; then the
grabber's latency, given or estimated from image motion."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from sacrum_data.errors import SyncError
from sacrum_data.ingest.clock.latency import LATENCY_GUESS_MS, estimate_latency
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


def latency_is_estimated(inputs: SubjectInputs, settings: SubjectSettings) -> bool:
    """Whether the grabber's latency will be estimated from image motion: recorded frame times of
    grabbed images (not a PLUS sequence's, which PLUS's own temporal calibration has aligned) and no
    `video_latency_ms` given."""
    return settings.video_latency_ms is None and inputs.frame_kind != FrameSourceKind.PLUS


def recorded_frame_times(
    inputs: SubjectInputs, settings: SubjectSettings, stamps: Int64Array | None
) -> Int64Array | None:
    """The frames' robot-clock times as far as they are known before a frame is decoded: a timestamps
    sidecar's (`stamps`, read already), less the latency given, or else less a typical one
    (`LATENCY_GUESS_MS`) where it is still to be estimated; None without a sidecar."""
    if inputs.timestamps is None or stamps is None:
        return None
    times = stamps.astype(np.int64)
    latency_ms = LATENCY_GUESS_MS if latency_is_estimated(inputs, settings) else settings.video_latency_ms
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

    Recorded times are capture times; the grabber's latency moves them back to when the images were
    acquired: `video_latency_ms` where given (0 keeps them), else as the image's motion at the sweeps'
    edges puts it (`estimate_latency`; where it cannot, the recorded times stay, and a note says why).
    A PLUS sequence's times are aligned by PLUS already; an image-motion estimate aligns what the frames
    show.

    Raises:
        SyncError: the sidecar does not fit the video, or image motion cannot time it.
    """
    sync = _clock(inputs, decoded, layout, settings, stamps, track)
    if sync.method == SyncMethod.IMAGE_MOTION:
        return sync
    if latency_is_estimated(inputs, settings):
        estimate = estimate_latency(sync, decoded.motion, layout)
        if estimate.latency_ms is None:
            return replace(sync, notes=(*sync.notes, estimate.note))
        return apply_latency(sync, decoded.pts_ns, estimate.latency_ms, layout, estimate.note)
    latency_ms = settings.video_latency_ms
    return apply_latency(sync, decoded.pts_ns, latency_ms, layout) if latency_ms else sync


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
