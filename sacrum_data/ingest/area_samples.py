"""A sparse sample of a frame's cut-out as `crop.crop_and_resize` makes it, from the pixels it covers alone.

Ingest measures image motion on every 4th pixel of every 4th row of each resized frame, and stores only
the few frames that bins take. Resizing every frame to take 1 pixel in 16 of it was the largest cost of
an ingest beyond the decode itself (a 290 x 520 cut-out to 258 x 272: about as long as decoding an MPEG-4
frame). `AreaSampler` computes those pixels directly: shrinking by area averaging (`cv2.INTER_AREA`) is
separable, each output pixel the weighted sum of the source pixels its cell covers, so a sampled output
pixel needs only the source rows and columns under its own cell.

The result is the same, pixel for pixel, as `crop_and_resize(...)[::step, ::step]`: the weights are
those OpenCV derives for a cell (a cell of `scale` source pixels from `d * scale`; partial pixels at its
ends weighted by their covered fraction, contributions under 1e-3 of a pixel left out), in 32-bit
floats, summed in the same order (along the row first, then down the column), and rounded half to even.
Where OpenCV resizes another way (no resize, an axis that grows, or whole-number factors on both axes,
which it averages in integers), `area_sampler` gives None and callers resize the whole frame. Callers
also compare the two on a frame before trusting the sampler (`matches`).
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from sacrum_data.records import Int64Array

__all__ = ["AreaSampler", "area_sampler"]

_SKIP = 1e-3
"""A cell's end that covers less than this of a source pixel takes no weight from it."""


@dataclass(frozen=True)
class _Axis:
    """One axis of a sampled area resize: for each sampled output index its taps (source index, weight),
    padded with zero weights to the same count."""

    index: Int64Array
    """(n, taps) source indices."""
    weight: npt.NDArray[np.float32]
    """(n, taps) weights; 0 for padding."""


@dataclass(frozen=True)
class AreaSampler:
    """Every `step`-th pixel of every `step`-th row of an area-averaged shrink of (H, W) frames."""

    source_hw: tuple[int, int]
    rows: Int64Array
    """The source rows the sampled output rows cover, increasing."""
    row_taps: _Axis
    """Taps down the columns, as positions into `rows`."""
    col_taps: _Axis
    pixels: Int64Array
    """Flat indices into a source frame of the pixels weighed along the rows, (rows x columns x taps)."""

    def sample(self, region: npt.NDArray[np.uint8]) -> npt.NDArray[np.uint8]:
        """The sampled pixels of `region` (the cut-out, at its own size) shrunk: (ceil(h / step),
        ceil(w / step)) uint8, as `crop_and_resize(region, whole, size_hw)[::step, ::step]`."""
        if (region.shape[0], region.shape[1]) != self.source_hw:
            raise ValueError(f"the sampler is for {self.source_hw} frames, got {region.shape}")
        cols, rows = self.col_taps, self.row_taps
        # The source pixels under each sampled output pixel's cell along its row, times their weights,
        # (source rows, sampled columns, taps); then summed tap by tap, as OpenCV sums them.
        picked = np.ascontiguousarray(region).ravel().take(self.pixels)
        along = (picked.reshape(len(self.rows), -1) * cols.weight.reshape(1, -1)).reshape(
            len(self.rows), *cols.index.shape
        )
        across = along[:, :, 0].copy()
        for t in range(1, along.shape[2]):
            across += along[:, :, t]
        down = across.take(rows.index, axis=0) * rows.weight[:, :, None]
        total = down[:, 0].copy()
        for t in range(1, down.shape[1]):
            total += down[:, t]
        return np.clip(np.rint(total, out=total), 0, 255, out=total).astype(np.uint8)

    def matches(self, region: npt.NDArray[np.uint8], resized: npt.NDArray[np.uint8], step: int) -> bool:
        """Whether the sample of `region` equals `resized[::step, ::step]` (the whole frame resized)."""
        return bool(np.array_equal(self.sample(region), resized[::step, ::step]))


def area_sampler(source_hw: tuple[int, int], size_hw: tuple[int, int], step: int) -> AreaSampler | None:
    """The sampler of (H, W) frames shrunk to `size_hw`, every `step`-th pixel; None where
    `crop_and_resize` does not average areas with fractional weights (module notes)."""
    (src_h, src_w), (out_h, out_w) = source_hw, size_hw
    if out_h > src_h or out_w > src_w or (out_h, out_w) == (src_h, src_w):
        return None
    scale_y, scale_x = 1.0 / (out_h / src_h), 1.0 / (out_w / src_w)
    if all(abs(s - round(s)) < sys.float_info.epsilon for s in (scale_x, scale_y)):
        return None
    row_taps, col_taps = _axis(src_h, out_h, scale_y, step), _axis(src_w, out_w, scale_x, step)
    rows = np.unique(row_taps.index)
    positions = np.searchsorted(rows, row_taps.index).astype(np.int64)
    pixels = (rows[:, None] * src_w + col_taps.index.reshape(1, -1)).ravel()
    return AreaSampler(source_hw, rows, _Axis(positions, row_taps.weight), col_taps, pixels)


def _axis(size: int, out: int, scale: float, step: int) -> _Axis:
    taps = [_cell_taps(size, d, scale) for d in range(0, out, step)]
    width = max(len(t) for t in taps)
    index = np.array([[s for s, _ in t] + [t[-1][0]] * (width - len(t)) for t in taps], dtype=np.int64)
    weight = np.array([[w for _, w in t] + [0.0] * (width - len(t)) for t in taps], dtype=np.float32)
    return _Axis(index, weight)


def _cell_taps(size: int, d: int, scale: float) -> list[tuple[int, float]]:
    """(source index, weight) of output cell `d`: the source pixels under [d * scale, (d + 1) * scale)."""
    start = d * scale
    end = start + scale
    cell = min(scale, size - start)
    last = min(math.floor(end), size - 1)
    first = min(math.ceil(start), last)
    taps = []
    if first - start > _SKIP:
        taps.append((first - 1, float(np.float32((first - start) / cell))))
    taps += [(s, float(np.float32(1.0 / cell))) for s in range(first, last)]
    if end - last > _SKIP:
        taps.append((last, float(np.float32(min(end - last, 1.0, cell) / cell))))
    return taps
