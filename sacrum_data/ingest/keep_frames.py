"""Which frames' images a decode keeps: those a bin may take, told frame by frame as they are decoded.

A bin takes a few frames near its centre, on a sweep, that do not repeat the frame before: about one frame
in eight of a recording. Only kept frames are resized whole and held (`decode.decode_frames`), which is
most of what ingest costs beyond the decode and most of its memory. A guess here never changes a result:
ingest checks that every frame it chose was kept, and otherwise decodes again up to the last one missing.

- With frame times known before decoding (a timestamps sidecar), the order in which each bin takes its
  frames is known too (`grid.bin_order`), but for repeats: a frame is kept while it lies among its bin's
  first `margin` frames (`pipeline.KEEP_MARGIN` times the frames a bin takes) not counting the repeats
  nearer the centre: those met so far (a probe landing at a sweep's start shows the same dark image
  frame after frame), and, of the nearer frames still to come, the share of repeats among the last
  frames on sweeps (a grabber that shows every other frame twice).
- With a clock still to be estimated from image motion, a frame is kept while the image slides, or slid
  within `SLIDE_REACH_S` before it: on a sweep the image slides with the probe; pausing, in the air or
  moving between sweeps it stands or changes without sliding. A sweep's first frames, before the slide
  shows, lie far from any bin's centre.
- Either way a frame whose motion is below `REPEAT_GUESS` of the typical motion so far (that of the
  frames on sweeps, or while the image slides) is taken for a repeat and not kept: half the fraction
  `repeats.repeated_frames` calls a repeat after the decode, by the whole recording's scale.
"""

from __future__ import annotations

import bisect
from collections import defaultdict, deque
from dataclasses import dataclass

import numpy as np

from sacrum_data.ingest.clock.bursts import MOVING_PX
from sacrum_data.ingest.grid import BinOrder
from sacrum_data.ingest.repeats import DUPLICATE_FRACTION, typical_motion
from sacrum_data.records import BoolArray

__all__ = ["KeepFrames", "KeepPass"]

SLIDE_REACH_S = 1.0
"""A frame up to 1 s after the image last slid may still be on the sweep (the probe slowing, stopping)."""
REPEAT_GUESS = DUPLICATE_FRACTION / 2
"""The fraction of the typical motion so far below which the decode takes a frame for a repeat."""
REPEAT_RATE_OF = 256
"""The share of repeats to come is that among the last 256 frames on sweeps."""
CADENCE_OF = 8
"""Repeats at a cadence: the last 8 gaps between repeats, none of 1 frame, the longest at most twice
the shortest."""
SCALE_EVERY = 64
SCALE_OF = 4096
"""The typical motion so far is that of the last 4096 frames on sweeps, taken again every 64 of them
(no guess before the first 64)."""


@dataclass(frozen=True)
class KeepFrames:
    """A rule for which frames' images to keep."""

    candidates: BoolArray | None = None
    """(N,) the only frames that may be kept (those on sweeps by times known before decoding, or those
    chosen already); a frame past its end is not kept."""
    order: BinOrder | None = None
    """Each bin's frames by times known before decoding, in the order it takes them: keep those within
    `margin` of the front of their bin, past the repeats before them."""
    margin: int = 0
    on_sweeps: BoolArray | None = None
    """(N,) the frames on sweeps by times known before decoding, whose motion sets the typical motion;
    None: those while the image slides (`near_slide`), else every frame."""
    near_slide: bool = False
    """Keep frames while the image slides (needs the in-plane shifts measured)."""
    skip_repeats: bool = True

    def start(self) -> KeepPass:
        """The decisions of one pass over the frames, from its first frame."""
        return KeepPass(self)


class KeepPass:
    """One decode pass's decisions: remembers the motion so far, when the image last slid and the repeats
    met in each bin's order."""

    def __init__(self, rule: KeepFrames) -> None:
        self._rule = rule
        self._motion: list[float] = []
        self._scale: float | None = None
        self._slid_ns: int | None = None
        self._last_repeat = False
        """Whether the frame before was taken for a repeat: repeats come in runs (a probe in the air)."""
        self._repeat_at: int | None = None
        self._repeat_gaps: deque[int] = deque(maxlen=CADENCE_OF)
        """The frames from each of the last repeats to the next."""
        self._entries: dict[int, list[tuple[int, int]]] = defaultdict(list)
        """Frame -> its (bin, rank) in `rule.order`."""
        self._repeat_ranks: dict[int, list[int]] = defaultdict(list)
        """Bin -> the ranks of the frames taken for repeats so far, sorted."""
        self._seen_ranks: dict[int, list[int]] = defaultdict(list)
        """Bin -> the ranks of the frames decoded so far, sorted."""
        self._recent: deque[bool] = deque(maxlen=REPEAT_RATE_OF)
        """Whether each of the last frames on sweeps was taken for a repeat."""
        self._recent_repeats = 0
        if rule.order is not None:
            for frame, b, rank in zip(rule.order.frame, rule.order.bin, rule.order.rank, strict=True):
                self._entries[int(frame)].append((int(b), int(rank)))

    def likely(self, index: int, pts_ns: int) -> bool:
        """Whether frame `index` may be kept, told before its motion is known (such a frame is resized
        whole at once; one that is not is only sampled, and resized afterwards if it is kept all the same:
        the first frame of a slide, or the first after a run of repeats, or a frame that did not repeat
        when one was due)."""
        if self._last_repeat or self._repeat_due(index):
            return False
        return self._candidate(index) and (not self._rule.near_slide or self._slid_within(pts_ns))

    def __call__(self, index: int, pts_ns: int, motion: float, shift_px: float) -> bool:
        """Whether frame `index` (the frames come in order, each once) is kept."""
        rule = self._rule
        if abs(shift_px) > MOVING_PX:
            self._slid_ns = pts_ns
        repeat = rule.skip_repeats and self._scale is not None and motion <= REPEAT_GUESS * self._scale
        if index and self._sets_scale(index, pts_ns):  # the first frame's motion is 0 by definition
            self._motion.append(motion)
            if len(self._motion) % SCALE_EVERY == 0:
                self._scale = typical_motion(np.asarray(self._motion[-SCALE_OF:]))
            if len(self._recent) == REPEAT_RATE_OF:
                self._recent_repeats -= self._recent[0]
            self._recent.append(repeat)
            self._recent_repeats += repeat
        self._last_repeat = repeat
        if repeat:
            if self._repeat_at is not None:
                self._repeat_gaps.append(index - self._repeat_at)
            self._repeat_at = index
        keep = not repeat and self._candidate(index) and (not rule.near_slide or self._slid_within(pts_ns))
        for b, rank in self._entries.get(index, ()):
            bisect.insort(self._seen_ranks[b], rank)
            if repeat:
                bisect.insort(self._repeat_ranks[b], rank)
        return keep

    def _repeat_due(self, index: int) -> bool:
        """Whether frame `index` likely repeats the one before by the cadence of the last repeats: a
        grabber faster than the scanner shows a frame twice every few frames (every 4th or 5th at 30 Hz
        of a 25 Hz scanner); taking one for a repeat costs only its samples if it is not."""
        gaps = self._repeat_gaps
        if len(gaps) < CADENCE_OF or self._repeat_at is None:
            return False
        shortest = min(gaps)
        since = index - self._repeat_at
        longest = max(gaps)
        return shortest >= 2 and longest <= 2 * shortest and shortest <= since <= longest

    def _sets_scale(self, index: int, pts_ns: int) -> bool:
        on_sweeps = self._rule.on_sweeps
        if on_sweeps is not None:
            return index < len(on_sweeps) and bool(on_sweeps[index])
        return not self._rule.near_slide or self._slid_within(pts_ns)

    def _candidate(self, index: int) -> bool:
        rule = self._rule
        if rule.order is not None:
            rate = self._recent_repeats / len(self._recent) if self._recent else 0.0
            for b, rank in self._entries.get(index, ()):
                repeats_met = bisect.bisect_left(self._repeat_ranks.get(b, []), rank)
                to_come = rank - bisect.bisect_left(self._seen_ranks.get(b, []), rank)
                if rank < rule.margin + repeats_met + rate * to_come:
                    return True
            return False
        candidates = rule.candidates
        return candidates is None or (index < len(candidates) and bool(candidates[index]))

    def _slid_within(self, pts_ns: int) -> bool:
        return self._slid_ns is not None and pts_ns - self._slid_ns <= SLIDE_REACH_S * 1e9
