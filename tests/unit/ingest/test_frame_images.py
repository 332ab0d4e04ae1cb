"""The images a decode keeps: in blocks by frame index, resized as kept or held as cut out within a
budget and resized when read, the same pixels either way."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
import pytest

from sacrum_data.ingest.crop import crop_and_resize
from sacrum_data.ingest.frame_images import BLOCK_FRAMES, FrameImages
from sacrum_data.records import CropBox

REGION_HW = (52, 29)
SIZE_HW = (27, 26)


def cut_outs(n: int) -> list[npt.NDArray[np.uint8]]:
    rng = np.random.default_rng(5)
    return [rng.integers(0, 256, REGION_HW, dtype=np.uint8) for _ in range(n)]


def resized(region: npt.NDArray[np.uint8]) -> npt.NDArray[np.uint8]:
    return crop_and_resize(region, CropBox(0, 0, REGION_HW[1], REGION_HW[0]), SIZE_HW)


def test_kept_images_are_held_in_blocks_and_read_back_by_frame_index() -> None:
    images = FrameImages((3, 2))
    kept = list(range(0, 3 * BLOCK_FRAMES, 2))
    for i in kept:
        images.add(i, np.full((3, 2), i % 251, np.uint8))
    images.n_frames = 3 * BLOCK_FRAMES
    assert len(images) == 3 * BLOCK_FRAMES
    assert [int(image[0, 0]) for image in images] == [i % 251 for i in kept]
    assert int(images[2 * BLOCK_FRAMES + 2][2, 1]) == (2 * BLOCK_FRAMES + 2) % 251
    assert images.holds(np.array([0, 1, 2])).tolist() == [True, False, True]


def test_an_image_made_in_the_spare_array_is_kept_without_a_copy_and_one_not_kept_is_overwritten() -> None:
    images = FrameImages((3, 2))
    for i in range(BLOCK_FRAMES + 2):
        spare = images.spare()
        spare[...] = i % 251
        if i % 3:
            images.add(i, spare)
    images.add(BLOCK_FRAMES + 5, np.full((3, 2), 7, np.uint8))  # from elsewhere: copied
    kept = [i for i in range(BLOCK_FRAMES + 2) if i % 3] + [BLOCK_FRAMES + 5]
    assert images.holds(np.array(kept)).all()
    assert not images.holds(np.array([0, 3, 6])).any()
    assert [int(image[1, 1]) for image in images] == [i % 251 for i in kept[:-1]] + [7]


def test_held_frames_are_resized_when_read_to_the_same_pixels_as_those_resized_when_kept() -> None:
    regions = cut_outs(BLOCK_FRAMES + 10)
    budget = (BLOCK_FRAMES + 3) * REGION_HW[0] * REGION_HW[1]
    images = FrameImages(SIZE_HW, REGION_HW, budget)
    held = []
    for i, region in enumerate(regions):
        if images.can_hold():
            images.hold(i, region)
            held.append(i)
        else:
            images.add(i, resized(region))
    assert held == list(range(BLOCK_FRAMES + 3))  # the budget, to the frame
    with pytest.raises(ValueError, match="no room"):
        images.hold(len(regions), regions[0])
    assert images.holds(np.arange(len(regions))).all()
    for i in (0, BLOCK_FRAMES + 2, BLOCK_FRAMES + 3, len(regions) - 1):
        np.testing.assert_array_equal(images[i], resized(regions[i]))
    assert sorted(images.kept()) == list(range(len(regions)))


def test_a_held_frame_is_a_copy_of_its_cut_out() -> None:
    region = cut_outs(1)[0]
    images = FrameImages(SIZE_HW, REGION_HW, 10 * region.size)
    images.hold(4, region)
    expected = resized(region)
    region[...] = 0  # the decode reuses nothing, but a held frame must not depend on it
    np.testing.assert_array_equal(images[4], expected)


def test_without_a_budget_or_a_region_nothing_is_held() -> None:
    assert not FrameImages(SIZE_HW).can_hold()
    assert not FrameImages(SIZE_HW, REGION_HW, REGION_HW[0] * REGION_HW[1] - 1).can_hold()
    assert FrameImages(SIZE_HW, REGION_HW, REGION_HW[0] * REGION_HW[1]).can_hold()


def test_a_held_frame_of_another_size_is_refused() -> None:
    images = FrameImages(SIZE_HW, REGION_HW, 10**6)
    with pytest.raises(ValueError, match="cut-outs are"):
        images.hold(0, np.zeros((REGION_HW[0], REGION_HW[1] + 1), np.uint8))


def test_a_held_frame_whose_check_fails_is_an_error_when_read() -> None:
    region = cut_outs(1)[0]
    seen: list[tuple[int, ...]] = []

    def check(cut_out: npt.NDArray[np.uint8], image: npt.NDArray[np.uint8]) -> bool:
        seen.append((*cut_out.shape, *image.shape))
        return False

    images = FrameImages(SIZE_HW, REGION_HW, 10**6, check)
    images.hold(3, region)
    with pytest.raises(RuntimeError, match="frame 3"):
        images[3]
    assert seen == [(*REGION_HW, *SIZE_HW)]


@pytest.mark.parametrize("threads", [1, 2, 3])
def test_a_stack_of_held_and_resized_frames_is_their_images_in_order(threads: int) -> None:
    regions = cut_outs(12)
    images = FrameImages(SIZE_HW, REGION_HW, 5 * REGION_HW[0] * REGION_HW[1])
    for i, region in enumerate(regions):
        if images.can_hold():
            images.hold(i, region)
        else:
            images.add(i, resized(region))
    order = np.array([11, 0, 4, 5, 4, 7, 0, 2, 9, 11, 3, 6, 1])  # held (0-4) and resized, some twice
    stacked = images.stack(order, threads=threads)
    assert stacked.shape == (len(order), *SIZE_HW)
    for k, i in enumerate(order):
        np.testing.assert_array_equal(stacked[k], resized(regions[i]))
    with pytest.raises(IndexError, match="frame 40 "):
        images.stack(np.array([1, 40, 2]), threads=threads)
