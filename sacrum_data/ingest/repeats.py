"""Which frames repeat the one before: the grabber showing the same scanner frame again, or a probe that
shows nothing new (in the air, standing still), by their image motion against the typical motion on sweeps.

`repeated_frames` decides it after the decode, for the bins (no bin takes a repeat while it has fresh
frames enough). The decode's guess as it goes (`keep_frames`) uses the same scale, as far as it has seen
it, at half the fraction, so that a frame it takes for a repeat is one in the end.
"""

from __future__ import annotations

import numpy as np

from sacrum_data.records import BoolArray, Float64Array

__all__ = ["DUPLICATE_FRACTION", "REPEAT_SCALE_PERCENTILE", "repeated_frames", "typical_motion"]

DUPLICATE_FRACTION = 0.2
"""A frame whose motion is below this fraction of the typical motion repeats the one before. On the
`paper` cohort's H.264 videos a repeat, re-encoded, still differs by up to 0.14 of the typical motion on
sweeps, a fresh frame on a sweep by 0.25 of it or more in 99 of 100 (docs/benchmarks.md, session 12)."""
REPEAT_SCALE_PERCENTILE = 75
"""The typical motion is the 75th percentile: repeats and still frames up to 3 in 4 do not set it."""


def typical_motion(motion: Float64Array) -> float:
    """The scale a repeat is told by: the `REPEAT_SCALE_PERCENTILE` of `motion` (0.0 when empty)."""
    return float(np.percentile(motion, REPEAT_SCALE_PERCENTILE)) if len(motion) else 0.0


def repeated_frames(motion: Float64Array, scale_from: BoolArray | None = None) -> BoolArray:
    """(N,) which frames repeat the one before: motion at most `DUPLICATE_FRACTION` of the typical motion
    of the frames `scale_from` (None: every frame).

    Ingest takes the scale from the frames on sweeps, where the image slides: over a whole recording the
    still frames between sweeps (probe in the air, pauses) can be most of it, and their scale lets
    re-encoded repeats pass for fresh frames (on the `paper` cohort of seed 0, 1,266 of 28,050 stored
    frames were repeats by the whole recording's median).
    """
    among = np.ones(len(motion), dtype=bool) if scale_from is None else np.array(scale_from, dtype=bool)
    among[:1] = False  # the first frame's motion is 0 by definition
    repeated: BoolArray = motion <= DUPLICATE_FRACTION * typical_motion(motion[among])
    repeated[:1] = False
    return repeated
