"""The sampled shrink: every 4th pixel of every 4th row, the same as resizing the whole frame."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from sacrum_data.ingest.area_samples import area_sampler
from sacrum_data.ingest.crop import DEFAULT_SIZE_HW, crop_and_resize
from sacrum_data.records import CropBox

STEP = 4


def frames(rng: np.random.Generator, hw: tuple[int, int]) -> list[np.ndarray]:
    """Noise, smooth speckle-like texture and flat areas with edges: rounding ties and all levels."""
    noise = rng.integers(0, 256, hw, dtype=np.uint8)
    smooth = cv2.GaussianBlur(noise, (0, 0), 2.5)
    steps = np.zeros(hw, np.uint8)
    steps[:, hw[1] // 3 :] = 255
    steps[hw[0] // 2 :, :] = 17
    return [noise, smooth, steps]


@pytest.mark.parametrize(
    "source_hw",
    [
        (500, 290),
        (520, 290),
        (600, 800),
        (273, 259),
        (272, 300),
        (400, 258),
        (544, 300),
        (545, 517),
        (1080, 1440),
    ],
)
def test_the_sample_is_the_whole_resize_sampled(source_hw: tuple[int, int]) -> None:
    sampler = area_sampler(source_hw, DEFAULT_SIZE_HW, STEP)
    assert sampler is not None
    whole = CropBox(0, 0, source_hw[1], source_hw[0])
    threads = cv2.getNumThreads()
    try:
        for n_threads in (1, threads):  # ingest's workers resize on one thread
            cv2.setNumThreads(n_threads)
            for frame in frames(np.random.default_rng(sum(source_hw)), source_hw):
                resized = crop_and_resize(frame, whole, DEFAULT_SIZE_HW)
                np.testing.assert_array_equal(sampler.sample(frame), resized[::STEP, ::STEP])
                assert sampler.matches(frame, resized, STEP)
    finally:
        cv2.setNumThreads(threads)


def test_random_sizes_and_strides_match_too() -> None:
    rng = np.random.default_rng(11)
    for _ in range(25):
        size_hw = (int(rng.integers(20, 300)), int(rng.integers(20, 300)))
        source_hw = (size_hw[0] + int(rng.integers(1, 400)), size_hw[1] + int(rng.integers(1, 400)))
        step = int(rng.integers(1, 6))
        sampler = area_sampler(source_hw, size_hw, step)
        if sampler is None:  # whole-number factors on both axes
            continue
        frame = frames(rng, source_hw)[int(rng.integers(0, 3))]
        resized = cv2.resize(frame, (size_hw[1], size_hw[0]), interpolation=cv2.INTER_AREA)
        np.testing.assert_array_equal(sampler.sample(frame), resized[::step, ::step], err_msg=f"{source_hw}")


@pytest.mark.parametrize(
    ("source_hw", "why"),
    [
        ((272, 258), "no resize"),
        ((544, 516), "whole-number factors: OpenCV averages in integers"),
        ((300, 200), "the width grows: bilinear"),
    ],
)
def test_other_resizes_have_no_sampler(source_hw: tuple[int, int], why: str) -> None:
    assert area_sampler(source_hw, DEFAULT_SIZE_HW, STEP) is None, why


def test_a_frame_of_another_size_is_refused() -> None:
    sampler = area_sampler((500, 290), DEFAULT_SIZE_HW, STEP)
    assert sampler is not None
    with pytest.raises(ValueError, match="500, 290"):
        sampler.sample(np.zeros((500, 291), np.uint8))
