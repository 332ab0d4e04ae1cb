"""The images a decode pass keeps, by frame index: resized as kept, or held as cut out and resized when read.

A decode keeps many more frames than the bins take: from image motion the clock is known only after the
whole video, so every frame where the image slides is kept (about 4,000 of a `paper` video's 6,300, of
which the bins take 825). Resizing each as it is kept was the largest cost of such an ingest beyond the
decode (0.5 ms a frame, docs/decisions.md, "Ingest speed"). A frame held instead is copied as cut out
(the crop, at its own size: about twice the bytes of the resized image) and resized only when read, so
only the frames the bins take are resized. Holding is bounded by a byte budget (`held_bytes`, split
among a run's workers); past it, kept frames are resized as before. Either way an image read is the
same array, pixel for pixel (`crop.crop_and_resize` of the same cut-out).

Images lie in blocks of `BLOCK_FRAMES`, not one array per frame, so that a worker's memory goes back as
a whole when its subject is done.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np
import numpy.typing as npt

from sacrum_data.ingest.crop import crop_and_resize
from sacrum_data.records import BoolArray, CropBox, Int64Array

__all__ = ["BLOCK_FRAMES", "FrameImages"]

BLOCK_FRAMES = 256
STACK_THREADS = 2
"""Threads `FrameImages.stack` resizes held frames on."""

Image = npt.NDArray[np.uint8]


class _Blocks:
    """Same-sized (H, W) uint8 images in slots, allocated a block of `BLOCK_FRAMES` at a time."""

    def __init__(self, size_hw: tuple[int, int]) -> None:
        self.size_hw = size_hw
        self._blocks: list[Image] = []
        self.slot: dict[int, int] = {}

    def __getitem__(self, slot: int) -> Image:
        image: Image = self._blocks[slot // BLOCK_FRAMES][slot % BLOCK_FRAMES]
        return image

    def spare(self) -> Image:
        """The slot the next image added lies in."""
        slot = len(self.slot)
        if slot // BLOCK_FRAMES == len(self._blocks):
            self._blocks.append(np.empty((BLOCK_FRAMES, *self.size_hw), np.uint8))
        return self[slot]

    def add(self, index: int, image: Image) -> None:
        target = self.spare()
        if image.ctypes.data != target.ctypes.data:
            target[...] = image
        self.slot[index] = len(self.slot)


class FrameImages:
    """The kept frames' images, (H, W) uint8 at `size_hw` each, by frame index; `len` counts every decoded
    frame. Frames `hold` keeps (up to `held_bytes` of cut-outs of `region_hw`) are resized when read."""

    def __init__(
        self,
        size_hw: tuple[int, int],
        region_hw: tuple[int, int] | None = None,
        held_bytes: int = 0,
        check: Callable[[Image, Image], bool] | None = None,
    ) -> None:
        """`check(cut_out, resized)` of each held frame when read: False is a bug (the pass measured the
        frame's motion on pixels other than its resized ones)."""
        self.size_hw = size_hw
        self._resized = _Blocks(size_hw)
        self._held = _Blocks(region_hw or (0, 0))
        area = self._held.size_hw[0] * self._held.size_hw[1]
        self._held_room = held_bytes // area if area else 0
        self._check = check
        self.n_frames = 0
        """Frames decoded, kept or not."""

    def __len__(self) -> int:
        return self.n_frames

    def __getitem__(self, index: int | np.integer[Any]) -> Image:
        """The frame's image at `size_hw`; a held frame's is resized by this call (a new array each)."""
        slot = self._resized.slot.get(int(index))
        if slot is not None:
            return self._resized[slot]
        return self._resize_held(int(index), None)

    def stack(self, indices: Int64Array, threads: int = STACK_THREADS) -> npt.NDArray[np.uint8]:
        """(K, H, W) the images of frames `indices` (a frame may come more than once) in one new array;
        held frames are resized straight into it, on `threads` threads (OpenCV's resize releases the
        GIL: after the decode the cores are free)."""
        out = np.empty((len(indices), *self.size_hw), np.uint8)

        def fill(part: range) -> None:
            for k in part:
                index = int(indices[k])
                slot = self._resized.slot.get(index)
                if slot is None:
                    self._resize_held(index, out[k])
                else:
                    out[k] = self._resized[slot]

        if threads <= 1 or len(indices) < 2 * threads:
            fill(range(len(indices)))
            return out
        with ThreadPoolExecutor(threads, thread_name_prefix="stack") as pool:
            list(pool.map(fill, [range(t, len(indices), threads) for t in range(threads)]))
        return out

    def _resize_held(self, index: int, out: Image | None) -> Image:
        held = self._held.slot.get(index)
        if held is None:
            raise IndexError(f"frame {index} was decoded but its image was not kept")
        region = self._held[held]
        h, w = self._held.size_hw
        image = crop_and_resize(region, CropBox(0, 0, w, h), self.size_hw, out=out)
        if self._check is not None and not self._check(region, image):
            raise RuntimeError(f"frame {index}: its motion was measured on pixels other than its image's")
        return image

    def __iter__(self) -> Iterator[Image]:
        return (self[i] for i in sorted(self.kept()))

    def kept(self) -> list[int]:
        """The indices of the frames kept, resized or held."""
        return [*self._resized.slot, *self._held.slot]

    def holds(self, indices: Int64Array) -> BoolArray:
        """(K,) whether each of the frames `indices` was kept, resized or held."""
        return np.array([int(i) in self._resized.slot or int(i) in self._held.slot for i in indices], bool)

    def can_hold(self) -> bool:
        """Whether `hold` has room for one more cut-out."""
        return len(self._held.slot) < self._held_room

    def hold(self, index: int, region: Image) -> None:
        """Keep frame `index` as its cut-out (copied), to resize when read; `can_hold` must be True."""
        if not self.can_hold():
            raise ValueError(f"no room to hold frame {index}: resize it and add it instead")
        if (region.shape[0], region.shape[1]) != self._held.size_hw:
            raise ValueError(f"held cut-outs are {self._held.size_hw}, got {region.shape}")
        self._held.add(index, region)

    def spare(self) -> Image:
        """The array the next image added will lie in, to resize a frame into: `add` of it keeps it
        without a copy; another image added, or none, overwrites it."""
        return self._resized.spare()

    def add(self, index: int, image: Image) -> None:
        """Keep frame `index`'s resized image (copied, unless it lies in `spare`)."""
        self._resized.add(index, image)
