"""The ultrasound region of a screen capture: its box, found from where pixels change, and the cut-out.

A frame grabber records the scanner's whole screen: the B-mode image plus static interface (text,
rulers, TGC curve, focus marker) and small overlays that change (a clock, a frame counter). The image is
the one large region whose pixels vary over a recording, so ``detect_ultrasound_region`` works on the
per-pixel temporal standard deviation of frames sampled across the whole video:

1. threshold the deviation map (Otsu, with a floor) into active pixels, keep those that change
   between most consecutive samples (not a cursor that passed once), and open it (drops thin
   changing strokes: clock digits, counters); the largest connected component is the image's core;
2. add components that line up with it along a whole side: a black band across the image (a bone
   shadow that never moves) splits the active area in two, and the box must cover both parts;
3. on a lower threshold, add the components that lie mostly inside the box or cover it: dim deep
   tissue and the tapered sides of a sector image extend the box.

No closing or dilation is used, so an overlay even a pixel away from the image (a frame counter
right below it) stays a separate component and is left out.

Frames with the probe in the air (reverberation only) and dark regions inside the image lower the
deviation locally but do not split the image's outline, so the box still covers the whole image.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable
from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

from sacrum_data.errors import RecordingError
from sacrum_data.records import CropBox, check_crop_box

__all__ = [
    "DEFAULT_SIZE_HW",
    "CropDetectConfig",
    "crop_and_resize",
    "detect_ultrasound_region",
]

_LOG = logging.getLogger(__name__)

DEFAULT_SIZE_HW = (272, 258)
"""The stored frame size, height x width, as the authors' loader."""
_STD_STEPS_PER_LEVEL = 4
"""Resolution of the deviation histogram that Otsu sees: quarter gray levels."""
_CHANGE_LEVELS = 2
"""A pixel "changes" between samples by more than this: above the flicker of lossy codecs on static UI."""
_MIN_PART_FRACTION = 0.0002
"""Components smaller than this fraction of the frame (about 100 px at 800 x 600) are noise."""


@dataclass(frozen=True)
class CropDetectConfig:
    """How ``detect_ultrasound_region`` separates the image from the interface around it."""

    min_frames: int = 10
    """Fewer sampled frames than this is an error: the variability map would be mostly noise."""
    min_std: float = 4.0
    """Floor of the activity threshold, in gray levels of temporal standard deviation."""
    low_threshold_ratio: float = 0.25
    """The edge-refinement threshold as a fraction of the activity threshold (at least
    0.75 ``min_std``, above the ringing that compression leaves next to the image)."""
    min_change_fraction: float = 0.25
    """An active pixel changes (by more than 2 gray levels) between at least this fraction of
    consecutive samples: a mouse cursor passing by varies a lot, but rarely."""
    open_px: int = 3
    """Opening kernel side: removes changing strokes thinner than this (clock digits, counters)."""
    min_box_fraction: float = 0.02
    """A box covering less than this fraction of the frame area is rejected as implausible."""
    max_side_fraction: float = 0.97
    """A box spanning more than this fraction of both the width and the height is the whole screen."""


def crop_and_resize(
    gray: npt.NDArray[np.uint8],
    box: CropBox,
    size_hw: tuple[int, int] = DEFAULT_SIZE_HW,
    out: npt.NDArray[np.uint8] | None = None,
) -> npt.NDArray[np.uint8]:
    """Cut ``box`` out of a gray frame and resize it to the stored size.

    Area averaging (``cv2.INTER_AREA``) when the box shrinks on both axes, which avoids aliasing the
    speckle; bilinear otherwise.

    Args:
        gray: A (H, W) uint8 frame.
        box: The ultrasound region; it must lie inside the frame.
        size_hw: The output (height, width).
        out: A C-contiguous (size_hw[0], size_hw[1]) uint8 array to write the result into.

    Returns:
        A C-contiguous (size_hw[0], size_hw[1]) uint8 array: `out`, when given.

    Raises:
        ConfigError: The box leaves the frame.
        ValueError: ``gray`` is not a 2-D uint8 array or ``size_hw`` is not positive.
    """
    if gray.ndim != 2 or gray.dtype != np.uint8:
        raise ValueError(f"crop_and_resize needs a (H, W) uint8 frame, got {gray.shape} {gray.dtype}")
    out_h, out_w = size_hw
    if out_h <= 0 or out_w <= 0:
        raise ValueError(f"size_hw must be positive, got {size_hw}")
    check_crop_box(box, (gray.shape[0], gray.shape[1]), source="this frame")
    region = gray[box.slices]
    if out is not None and (
        out.shape != (out_h, out_w) or out.dtype != np.uint8 or not out.flags.c_contiguous
    ):
        raise ValueError(f"out must be a C-contiguous {size_hw} uint8 array, got {out.shape} {out.dtype}")
    if (box.h, box.w) == (out_h, out_w):
        if out is None:
            return np.ascontiguousarray(region)
        out[...] = region
        return out
    shrinks = out_h <= box.h and out_w <= box.w
    interpolation = cv2.INTER_AREA if shrinks else cv2.INTER_LINEAR
    resized = cv2.resize(region, (out_w, out_h), dst=out, interpolation=interpolation)
    return np.asarray(resized, dtype=np.uint8)


def detect_ultrasound_region(
    frames: Iterable[npt.NDArray[np.uint8]],
    *,
    config: CropDetectConfig | None = None,
    source: str = "the video",
) -> CropBox:
    """Find the ultrasound image box in a screen capture from where pixels change over time.

    Feed 50-200 frames sampled across the whole recording, e.g. ``iter_video_frames(path,
    every=max(1, n // 100))``: the statistics are accumulated one frame at a time, so an iterator is
    fine and memory stays at a few frame-sized arrays.

    Args:
        frames: Gray (H, W) uint8 frames of one recording, all of the same shape.
        config: Thresholds and kernel sizes; the defaults suit 8-bit screen captures.
        source: The recording's name, for error messages.

    Returns:
        The box that covers the whole ultrasound image.

    Raises:
        RecordingError: Too few frames, frames of different shapes, nothing changes, or the region
            found is implausible (tiny, or the whole screen); the message suggests setting
            ``crop: [x, y, w, h]`` in session.yaml.
    """
    cfg = config or CropDetectConfig()
    variability = _measure_variability(frames, cfg, source)
    std, n_frames = variability.std(), variability.n_frames
    high = _activity_threshold(std, cfg, source)
    often = variability.change_fraction() >= cfg.min_change_fraction
    core = _merge_components(_opened((std > high) & often, cfg.open_px), None)
    if core is None:
        raise _implausible(f"no region of changing pixels is wider than {cfg.open_px} px", std, source)
    low = max(0.75 * cfg.min_std, cfg.low_threshold_ratio * high)
    edges = _merge_components(_opened((std > low) & often, cfg.open_px), core) or core
    box = CropBox(edges[0], edges[1], edges[2] - edges[0], edges[3] - edges[1])
    _check_plausible(box, std, cfg, source)
    _LOG.info(
        "Ultrasound region of %s: %s from %d frames (activity threshold %.1f, edge threshold %.1f)",
        source,
        box,
        n_frames,
        high,
        low,
    )
    return box


_Edges = tuple[int, int, int, int]
"""A box as (x0, y0, x1, y1), end-exclusive: easier to refine than (x, y, w, h)."""


class _Variability:
    """Per-pixel statistics of a frame stream: temporal standard deviation, and how often it changes."""

    def __init__(self, source: str) -> None:
        self._source = source
        self.n_frames = 0
        self._total = np.zeros((0, 0))
        self._squares = np.zeros((0, 0))
        self._changes = np.zeros((0, 0), np.uint32)
        self._previous = np.zeros((0, 0), np.uint8)

    def add(self, frame: npt.NDArray[np.uint8]) -> None:
        if frame.ndim != 2 or frame.dtype != np.uint8:
            raise RecordingError(
                f"Crop detection for {self._source} needs gray (H, W) uint8 frames; sampled frame "
                f"{self.n_frames} is {frame.shape} {frame.dtype}."
            )
        frame = np.ascontiguousarray(frame)
        if self.n_frames == 0:
            shape = (frame.shape[0], frame.shape[1])
            self._total, self._squares = np.zeros(shape), np.zeros(shape)
            self._changes = np.zeros(shape, np.uint32)
        elif frame.shape != self._total.shape:
            raise RecordingError(
                f"Crop detection for {self._source}: sampled frame {self.n_frames} has shape "
                f"{frame.shape}, the first had {self._total.shape}; the video changes size. Set "
                f"crop: [x, y, w, h] in session.yaml."
            )
        else:
            self._changes += cv2.absdiff(frame, self._previous) > _CHANGE_LEVELS
        cv2.accumulate(frame, self._total)
        cv2.accumulateSquare(frame, self._squares)
        self._previous = frame
        self.n_frames += 1

    def std(self) -> npt.NDArray[np.float32]:
        """(H, W) temporal standard deviation in gray levels."""
        mean = self._total / self.n_frames
        return np.sqrt(np.maximum(self._squares / self.n_frames - mean * mean, 0.0)).astype(np.float32)

    def change_fraction(self) -> npt.NDArray[np.float32]:
        """(H, W) fraction of consecutive sample pairs that differ by more than ``_CHANGE_LEVELS``."""
        return (self._changes / max(self.n_frames - 1, 1)).astype(np.float32)


def _measure_variability(
    frames: Iterable[npt.NDArray[np.uint8]], cfg: CropDetectConfig, source: str
) -> _Variability:
    variability = _Variability(source)
    for frame in frames:
        variability.add(frame)
    if variability.n_frames < cfg.min_frames:
        raise RecordingError(
            f"Crop detection for {source} got {variability.n_frames} frames, needs at least "
            f"{cfg.min_frames} sampled across the recording. Pass more frames or set crop: [x, y, w, h] "
            f"in session.yaml."
        )
    return variability


def _activity_threshold(std: npt.NDArray[np.float32], cfg: CropDetectConfig, source: str) -> float:
    """Otsu's threshold on the deviation map, at least ``cfg.min_std``."""
    if float(std.max()) <= cfg.min_std:
        raise _implausible(f"no pixel varies by more than {cfg.min_std} gray levels", std, source)
    levels = np.clip(std * _STD_STEPS_PER_LEVEL, 0, 255).astype(np.uint8)
    otsu, _ = cv2.threshold(levels, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    return max(float(otsu) / _STD_STEPS_PER_LEVEL, cfg.min_std)


def _opened(active: npt.NDArray[np.bool_], size_px: int) -> npt.NDArray[np.uint8]:
    """Active pixels without strokes thinner than ``size_px`` (clock digits, counters), as 0/1."""
    kernel = np.ones((size_px, size_px), np.uint8)
    return np.asarray(cv2.morphologyEx(active.astype(np.uint8), cv2.MORPH_OPEN, kernel), dtype=np.uint8)


def _merge_components(mask: npt.NDArray[np.uint8], start: _Edges | None) -> _Edges | None:
    """Grow a box over the mask's components that belong to the image.

    Starting from ``start`` (or the largest component), a component joins when most of it lies in
    the box (the image's own dim or tapered parts), when it covers most of the box (the whole image
    around a core found on a higher threshold) or when it lines up with the box along a whole side
    (the part beyond a black band across the image). Nothing is closed or dilated, so an overlay
    a pixel or more away from the image stays a component of its own and is left out.
    """
    n_labels, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    if n_labels < 2:
        return start
    areas = stats[:, cv2.CC_STAT_AREA]
    parts = {
        label: (int(s[0]), int(s[1]), int(s[0] + s[2]), int(s[1] + s[3]))
        for label, s in enumerate(stats)
        if label and areas[label] >= _MIN_PART_FRACTION * mask.size
    }
    if not parts:
        return start
    box = start or parts[max(parts, key=lambda label: areas[label])]
    merged = True
    while merged:
        merged = False
        inside = np.bincount(labels[box[1] : box[3], box[0] : box[2]].ravel(), minlength=n_labels)
        for label, part in list(parts.items()):
            area, box_area = int(areas[label]), (box[2] - box[0]) * (box[3] - box[1])
            dense = area >= 0.3 * (part[2] - part[0]) * (part[3] - part[1])
            big = (part[2] - part[0]) * (part[3] - part[1]) >= 0.01 * box_area
            covers = inside[label] >= 0.5 * min(area, box_area)
            if covers or (dense and big and _lines_up(box, part)):
                box = (min(box[0], part[0]), min(box[1], part[1]), max(box[2], part[2]), max(box[3], part[3]))
                del parts[label]
                merged = True
    return box


def _lines_up(box: _Edges, part: _Edges) -> bool:
    """Whether ``part`` sits above/below ``box`` sharing its columns, or beside it sharing its rows."""
    for lo, hi, across_lo, across_hi in ((0, 2, 1, 3), (1, 3, 0, 2)):
        overlap = min(box[hi], part[hi]) - max(box[lo], part[lo])
        part_span, box_span = part[hi] - part[lo], box[hi] - box[lo]
        gap = max(part[across_lo] - box[across_hi], box[across_lo] - part[across_hi])
        box_depth = box[across_hi] - box[across_lo]
        if overlap >= 0.7 * part_span and part_span >= 0.5 * box_span and gap <= 0.5 * box_depth:
            return True
    return False


def _check_plausible(box: CropBox, std: npt.NDArray[np.float32], cfg: CropDetectConfig, source: str) -> None:
    height, width = std.shape
    if box.w * box.h < cfg.min_box_fraction * width * height:
        raise _implausible(f"the changing region {box} is too small for an ultrasound image", std, source)
    if box.w > cfg.max_side_fraction * width and box.h > cfg.max_side_fraction * height:
        raise RecordingError(
            f"The changing region of {source} is the whole {width} x {height} frame, so no ultrasound "
            f"image box can be told apart from the screen around it. If the frames hold only the "
            f"image, set crop: [0, 0, {width}, {height}] in session.yaml; otherwise set "
            f"crop: [x, y, w, h] to the image box."
        )


def _implausible(problem: str, std: npt.NDArray[np.float32], source: str) -> RecordingError:
    height, width = std.shape
    return RecordingError(
        f"Cannot find the ultrasound image in {source} ({width} x {height}): {problem}. "
        f"Is it a screen capture of a live scan? Set crop: [x, y, w, h] in session.yaml to the image box."
    )
