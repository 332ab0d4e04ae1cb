"""What a clock is: how frame times were found (`SyncMethod`), the times and how far to trust them."""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

import numpy as np

from sacrum_data.ingest.sweeps import SweepLayout
from sacrum_data.records import Int64Array


class SyncMethod(StrEnum):
    """How the frame times on the robot clock were found, in order of preference."""

    TIMESTAMPS = "timestamps-csv"
    """Per-frame timestamps from the grabber's sidecar file."""
    BAG_FRAMES = "bag-frames"
    """Frames recorded in the bag itself, with header stamps."""
    PLUS_SEQUENCE = "plus-sequence"
    """Frames and poses of one PLUS sequence, timed by its per-frame timestamps: one clock, none to align."""
    SESSION_START = "session-video-start"
    """`video_start_ns` given in session.yaml, plus the video's presentation times."""
    IMAGE_MOTION = "image-motion"
    """Estimated: image motion matched against the probe's sweeps."""


@dataclass(frozen=True)
class SyncConfig:
    """Limits of the motion-based estimate."""

    min_confidence: float = 0.5
    """Correlation of image motion with sweep motion below which the estimate is an error."""
    accept_low_confidence: bool = False
    """Use an estimate below `min_confidence` anyway (it is still reported and flagged)."""


@dataclass(frozen=True)
class SyncResult:
    """Frame times on the robot clock and how trustworthy they are."""

    method: SyncMethod
    frame_time_ns: Int64Array
    """(N,) robot-clock time of every frame."""
    offset_ns: int
    """Robot-clock time minus presentation time at frame `offset_frame`, the first frame timed inside the
    first sweep: what times the frames that go into bins. Frames lost before it (the grabber dropping
    frames while the probe is in the air, which no image shows) make earlier frames' offsets differ."""
    offset_frame: int
    """Index of the frame `offset_ns` is given at (`clock_offset`)."""
    residual_ms: float
    """Spread of the frame times around one constant offset (jitter, drift, drops)."""
    confidence: float
    """1 for recorded timestamps; for an estimate, the correlation it rests on."""
    notes: tuple[str, ...] = ()
    pinned_by_slide: bool = False
    """An image-motion estimate pinned where the image's slide matches the probe's travel
    (`find_anchors`), good to a fraction of a frame; else its edges are good to about a frame."""
    latency_ms: float = 0.0
    """How far before their recorded times the frames were moved: a grabber's latency, given
    (`video_latency_ms`) or estimated (`estimate_latency`); 0 for an image-motion estimate."""
    latency_estimated: bool = False
    """`latency_ms` was estimated from the image's motion, not given."""


def clock_offset(pts_ns: Int64Array, frame_time_ns: Int64Array, layout: SweepLayout) -> tuple[int, int]:
    """The frame a clock's offset is given at, and the offset there (robot time minus presentation time).

    The frame is the first one timed inside the first sweep (frame 0 if none is). Offsets differ along a
    video where the grabber dropped frames (constant-rate presentation times): the offset at the video's
    first frame may be frames off for every frame that goes into a bin, this one is not.

    Args:
        pts_ns: (N,) presentation times as decoded.
        frame_time_ns: (N,) the frames' robot-clock times.
        layout: The sweeps, on the robot clock.
    """
    first = layout.sweeps[0]
    inside = np.flatnonzero((frame_time_ns >= first.start_ns) & (frame_time_ns <= first.end_ns))
    index = int(inside[0]) if inside.size else 0
    return index, int(frame_time_ns[index] - pts_ns[index])
