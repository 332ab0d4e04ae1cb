"""Image motion between consecutive frames, measured on a sparse sample of each resized frame: the amount
of change (which frames repeat the one before, `repeats`) and the in-plane slide (the clock's anchors,
`clock.anchors`)."""

from __future__ import annotations

import cv2
import numpy as np
import numpy.typing as npt

__all__ = ["FrameMotion", "mean_abs_change"]


class FrameMotion:
    """Each frame's motion from the one before (`mean_abs_change` of their samples) and, when measured, its
    in-plane shift (phase correlation of the samples), in order."""

    def __init__(self, measure_shift: bool) -> None:
        self.measure_shift = measure_shift
        self.moves: list[float] = []
        self.shifts: list[float] = []
        self._previous: npt.NDArray[np.uint8] | None = None
        self._previous_small: npt.NDArray[np.float32] | None = None
        self._window: npt.NDArray[np.float32] | None = None

    def measure(self, sampled: npt.NDArray[np.uint8]) -> tuple[float, float]:
        """The motion and shift (0 unless measured) of the next frame, from its sample."""
        previous, self._previous = self._previous, sampled
        self.moves.append(0.0 if previous is None else mean_abs_change(previous, sampled))
        if not self.measure_shift:
            return self.moves[-1], 0.0
        small = sampled.astype(np.float32)
        if self._window is None:
            self._window = np.asarray(cv2.createHanningWindow((small.shape[1], small.shape[0]), cv2.CV_32F))
        before, self._previous_small = self._previous_small, small
        self.shifts.append(
            0.0 if before is None else float(cv2.phaseCorrelate(before, small, self._window)[0][0])
        )
        return self.moves[-1], self.shifts[-1]


def mean_abs_change(before: npt.NDArray[np.uint8], after: npt.NDArray[np.uint8]) -> float:
    """The mean absolute difference of two uint8 images, rounded to float32: numpy's mean of their float32
    difference, the motion ingest measured before, to the bit where its float32 sum is exact (images
    under 2**24 / 255 pixels; beyond, this one is the exact mean), in a third of its time."""
    return float(np.float32(cv2.norm(before, after, cv2.NORM_L1) / before.size))
