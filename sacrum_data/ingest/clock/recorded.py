"""Frame times that were recorded or given: a timestamps sidecar, stamps in the bag, a start time, and a
known grabber latency applied to them."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from sacrum_data.errors import SyncError
from sacrum_data.ingest.clock.result import SyncMethod, SyncResult, clock_offset
from sacrum_data.ingest.sweeps import SweepLayout
from sacrum_data.records import Int64Array


def sync_from_timestamps(
    pts_ns: Int64Array, stamps_ns: Int64Array, method: SyncMethod, layout: SweepLayout
) -> SyncResult:
    """Frames that came with their own robot-clock timestamps (sidecar file or bag messages)."""
    if len(stamps_ns) != len(pts_ns):
        raise SyncError(f"{len(stamps_ns)} timestamps for {len(pts_ns)} video frames.")
    frame_time = stamps_ns.astype(np.int64)
    offsets = frame_time - pts_ns
    # With dropped frames (constant-rate presentation times and true capture times) the offsets grow
    # along the video; the spread is reported as the residual.
    frame, offset = clock_offset(pts_ns, frame_time, layout)
    residual = float(np.sqrt(np.mean((offsets - np.median(offsets)).astype(np.float64) ** 2)) * 1e-6)
    return SyncResult(method, frame_time, offset, frame, residual, 1.0)


def sync_from_start(pts_ns: Int64Array, video_start_ns: int, layout: SweepLayout) -> SyncResult:
    """Frames timed by a known robot-clock time of the video's first frame."""
    frame_time = pts_ns - pts_ns[0] + video_start_ns
    frame, offset = clock_offset(pts_ns, frame_time, layout)
    return SyncResult(SyncMethod.SESSION_START, frame_time, offset, frame, 0.0, 1.0)


def apply_latency(
    sync: SyncResult,
    pts_ns: Int64Array,
    latency_ms: float,
    layout: SweepLayout,
    estimated_note: str | None = None,
) -> SyncResult:
    """Recorded frame times moved back by a grabber's latency, the offset found again.

    Recorded times are capture times; a frame's image was acquired `latency_ms` before its time.

    Args:
        sync: a clock from recorded times (not an image-motion estimate, which aligns the images already).
        pts_ns: (N,) presentation times as decoded.
        latency_ms: the grabber's latency.
        layout: the sweeps, on the robot clock.
        estimated_note: how the latency was estimated (`estimate_latency`); None: it was given.
    """
    frame_time = sync.frame_time_ns - round(latency_ms * 1e6)
    frame, offset = clock_offset(pts_ns, frame_time, layout)
    given = f"frames acquired {latency_ms:g} ms before their recorded times (video_latency_ms)"
    return replace(
        sync,
        frame_time_ns=frame_time,
        offset_ns=offset,
        offset_frame=frame,
        notes=(*sync.notes, estimated_note or given),
        latency_ms=latency_ms,
        latency_estimated=estimated_note is not None,
    )
