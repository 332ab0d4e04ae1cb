"""Frozen records that flow between the ingest stages: pose tracks, frame times, sweeps and bins."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np
import numpy.typing as npt

Int64Array = npt.NDArray[np.int64]
Float64Array = npt.NDArray[np.float64]


class PoseKind(StrEnum):
    """Where a pose stream comes from in a recording."""

    MESSAGE = "message"
    """A topic whose messages are (or contain) a pose: PoseStamped, Odometry, a custom type, ..."""
    TF = "tf"
    """A parent -> child chain composed from /tf (and /tf_static) transforms."""


@dataclass(frozen=True)
class PoseCandidate:
    """One stream in a recording that could be the probe's pose."""

    topic: str
    msgtype: str
    kind: PoseKind
    count: int
    rate_hz: float
    moving: bool
    """False for a stream that does not move (a static transform, a parked tool): never chosen."""
    parent_frame: str = ""
    child_frame: str = ""
    field_path: str = ""
    """Where the pose sits inside the message, e.g. 'pose.pose' for Odometry; '' for TF."""

    @property
    def label(self) -> str:
        """How a user names this candidate: the topic, or 'topic parent->child' for TF chains."""
        if self.kind == PoseKind.TF:
            return f"{self.topic} {self.parent_frame}->{self.child_frame}"
        return self.topic


@dataclass(frozen=True)
class PoseTrack:
    """A probe pose stream on the robot clock, sorted by time; N samples.

    Attributes:
        timestamp_ns: header stamps (N,), strictly increasing after cleaning.
        log_time_ns: record times (N,) of the same messages.
        position_mm: (N, 3) in the recording's base frame.
        orientation_xyzw: (N, 4) unit quaternions.
    """

    timestamp_ns: Int64Array
    log_time_ns: Int64Array
    position_mm: Float64Array
    orientation_xyzw: Float64Array
    source: PoseCandidate
    frame_id: str = ""
    notes: tuple[str, ...] = field(default=())
    """What was noticed and handled while reading (duplicates removed, clock disagreements, ...)."""

    def __len__(self) -> int:
        return int(self.timestamp_ns.shape[0])
