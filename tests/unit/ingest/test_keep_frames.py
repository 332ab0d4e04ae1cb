"""Which frames' images a decode keeps, decided frame by frame."""

from __future__ import annotations

import numpy as np

from sacrum_data.ingest.keep_frames import MEDIAN_EVERY, SLIDE_REACH_S, KeepFrames

PERIOD_NS = 33_333_333


def decisions(rule: KeepFrames, motion: np.ndarray, shift: np.ndarray) -> np.ndarray:
    keeps = rule.start()
    return np.array(
        [
            keeps(i, i * PERIOD_NS, float(m), float(s))
            for i, (m, s) in enumerate(zip(motion, shift, strict=True))
        ]
    )


def test_frames_on_sweeps_are_kept_and_none_past_the_known_ones() -> None:
    on_sweeps = np.zeros(100, dtype=bool)
    on_sweeps[20:60] = True
    kept = decisions(KeepFrames(candidates=on_sweeps), np.full(120, 5.0), np.zeros(120))
    np.testing.assert_array_equal(kept[:100], on_sweeps)
    assert not kept[100:].any()


def test_frames_that_barely_change_are_taken_for_repeats_once_the_median_is_known() -> None:
    motion = np.full(300, 5.0)
    motion[[10, 70, 71, 200]] = 0.1  # 2 % of the median: repeats
    motion[150] = 1.0  # 20 %: a slow frame, not a repeat
    kept = decisions(KeepFrames(), motion, np.zeros(300))
    assert np.flatnonzero(~kept).tolist() == [70, 71, 200]  # frame 10 comes before the first median
    assert decisions(KeepFrames(skip_repeats=False), motion, np.zeros(300)).all()
    assert MEDIAN_EVERY <= 70


def test_with_an_estimated_clock_frames_are_kept_while_the_image_slides_and_a_second_after() -> None:
    n = 400
    shift = np.zeros(n)
    shift[100:200] = 1.0  # a sweep: the image slides by a pixel a frame
    shift[100:200:2] = 0.0  # every other frame a repeat, which does not slide
    kept = decisions(KeepFrames(near_slide=True, skip_repeats=False), np.full(n, 5.0), shift)
    reach = int(SLIDE_REACH_S * 1e9 // PERIOD_NS)
    assert np.flatnonzero(kept).tolist() == list(range(101, 199 + reach + 1))


def test_likely_is_told_before_the_frames_motion_and_never_misses_a_candidate() -> None:
    candidates = np.array([False, True, True, False])
    keeps = KeepFrames(candidates=candidates).start()
    assert [keeps.likely(i, i * PERIOD_NS) for i in range(5)] == [False, True, True, False, False]
    sliding = KeepFrames(near_slide=True, skip_repeats=False).start()
    assert not sliding.likely(0, 0)
    # The first frame of a slide is not likely (nothing slid before it) but kept once its shift is known.
    assert sliding(0, 0, 5.0, 1.0)
    assert sliding.likely(1, PERIOD_NS)
