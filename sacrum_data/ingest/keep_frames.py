"""Which frames' images a decode keeps: those a bin may take, told frame by frame as they are decoded.

A bin takes a few frames near its centre, on a sweep, that do not repeat the frame before: about one frame
in eight of a recording. Only kept frames are resized whole and held (`decode.decode_frames`), which is
most of what ingest costs beyond the decode and most of its memory. A guess here never changes a result:
ingest checks that every frame it chose was kept, and otherwise decodes again up to the last one missing.

- With frame times known before decoding (a timestamps sidecar), the frames the bins would take are
  known too, but for repeats: the caller gives each bin's nearest frames, twice as many as it takes
  (`candidates`, `pipeline.KEEP_MARGIN`).
- With a clock still to be estimated from image motion, a frame is kept while the image slides, or slid
  within `SLIDE_REACH_S` before it: on a sweep the image slides with the probe; pausing, in the air or
  moving between sweeps it stands or changes without sliding. A sweep's first frames, before the slide
  shows, lie far from any bin's centre.
- Either way a frame that barely changed from the one before (below `REPEAT_GUESS` of the median
  motion so far) is taken for a repeat, which no bin takes (`decode.repeated_frames` decides that after
  the decode, by a larger fraction of the typical motion on sweeps, which the median of a stretch with
  still frames in it does not exceed).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sacrum_data.ingest.clock.bursts import MOVING_PX
from sacrum_data.records import BoolArray

__all__ = ["KeepFrames", "KeepPass"]

SLIDE_REACH_S = 1.0
"""A frame up to 1 s after the image last slid may still be on the sweep (the probe slowing, stopping)."""
REPEAT_GUESS = 0.1
"""Half the fraction of the typical motion below which ingest calls a frame a repeat."""
MEDIAN_EVERY = 64
MEDIAN_OF = 4096
"""The median motion so far is that of the last 4096 frames, taken again every 64 (none before 64)."""


@dataclass(frozen=True)
class KeepFrames:
    """A rule for which frames' images to keep."""

    candidates: BoolArray | None = None
    """(N,) the only frames that may be kept (those on sweeps by times known before decoding, or those
    chosen already); a frame past its end is not kept."""
    near_slide: bool = False
    """Keep frames while the image slides (needs the in-plane shifts measured)."""
    skip_repeats: bool = True

    def start(self) -> KeepPass:
        """The decisions of one pass over the frames, from its first frame."""
        return KeepPass(self)


class KeepPass:
    """One decode pass's decisions: remembers the motion so far and when the image last slid."""

    def __init__(self, rule: KeepFrames) -> None:
        self._rule = rule
        self._motion: list[float] = []
        self._median: float | None = None
        self._slid_ns: int | None = None

    def likely(self, index: int, pts_ns: int) -> bool:
        """Whether frame `index` may be kept, told before its motion is known (such a frame is resized
        whole at once; one that is not is only sampled, and resized afterwards if it is kept all the same:
        the first frame of a slide)."""
        return self._candidate(index) and (not self._rule.near_slide or self._slid_within(pts_ns))

    def __call__(self, index: int, pts_ns: int, motion: float, shift_px: float) -> bool:
        """Whether frame `index` (the frames come in order, each once) is kept."""
        rule = self._rule
        if index:  # the first frame's motion is 0 by definition
            self._motion.append(motion)
        if index and index % MEDIAN_EVERY == 0:
            self._median = float(np.median(self._motion[-MEDIAN_OF:]))
        if abs(shift_px) > MOVING_PX:
            self._slid_ns = pts_ns
        if rule.skip_repeats and self._median is not None and motion <= REPEAT_GUESS * self._median:
            return False
        return self._candidate(index) and (not rule.near_slide or self._slid_within(pts_ns))

    def _candidate(self, index: int) -> bool:
        candidates = self._rule.candidates
        return candidates is None or (index < len(candidates) and bool(candidates[index]))

    def _slid_within(self, pts_ns: int) -> bool:
        return self._slid_ns is not None and pts_ns - self._slid_ns <= SLIDE_REACH_S * 1e9
