"""Which frames' images a decode keeps, decided frame by frame."""

from __future__ import annotations

import numpy as np

from sacrum_data.ingest.grid import BinOrder
from sacrum_data.ingest.keep_frames import CADENCE_OF, SCALE_EVERY, SLIDE_REACH_S, KeepFrames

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


def test_frames_that_barely_change_are_taken_for_repeats_once_the_typical_motion_is_known() -> None:
    motion = np.full(300, 5.0)
    motion[[10, 70, 71, 200]] = 0.1  # 2 % of the typical motion: repeats
    motion[150] = 1.0  # 20 %: a slow frame, not a repeat
    kept = decisions(KeepFrames(), motion, np.zeros(300))
    assert np.flatnonzero(~kept).tolist() == [70, 71, 200]  # frame 10 comes before the first scale
    assert decisions(KeepFrames(skip_repeats=False), motion, np.zeros(300)).all()
    assert SCALE_EVERY <= 70


def test_the_typical_motion_is_that_of_the_frames_on_sweeps_not_of_the_still_frames_between() -> None:
    # 4 frames in 5 stand still between sweeps (probe in the air): by all frames the typical motion is
    # theirs and a dark, barely changing frame on a sweep (0.3 of 5.0) passes for fresh.
    n = 1000
    on_sweeps = np.zeros(n, dtype=bool)
    on_sweeps[400:600] = True
    motion = np.where(on_sweeps, 5.0, 0.05)
    motion[[550, 551]] = 0.3
    by_sweeps = decisions(KeepFrames(on_sweeps=on_sweeps), motion, np.zeros(n))
    assert not by_sweeps[[550, 551]].any()
    assert by_sweeps[on_sweeps].sum() == 198
    assert decisions(KeepFrames(), motion, np.zeros(n))[[550, 551]].all()


def test_a_bin_whose_nearest_frames_repeat_keeps_as_many_fresh_ones_beyond() -> None:
    # One bin's frames 100..129 in the order the bin takes them: nearest its centre (frame 112) first.
    frames = 100 + np.argsort(np.abs(np.arange(30) - 12.0), kind="stable")
    order = BinOrder(frames, np.zeros(30, dtype=np.int64), np.arange(30, dtype=np.int64))
    on_sweeps = np.ones(200, dtype=bool)  # the typical motion is known from frame 64 on
    motion = np.full(200, 5.0)
    motion[100:114] = 0.01  # the probe landing on the sweep: its first frames show nothing new
    rule = KeepFrames(order=order, margin=4, on_sweeps=on_sweeps)
    assert np.flatnonzero(decisions(rule, motion, np.zeros(200))).tolist() == [114, 115, 116, 117]
    # With no repeats, the 4 nearest its centre; the repeats count only once met (these come first).
    fresh = decisions(rule, np.full(200, 5.0), np.zeros(200))
    assert np.flatnonzero(fresh).tolist() == [110, 111, 112, 113]


def test_where_every_other_frame_repeats_a_bin_keeps_its_near_side_fresh_frames_that_come_first() -> None:
    # A grabber at twice the scanner's rate: every odd frame repeats. The bin (frames 300..329, centre
    # 315) takes the 4 fresh frames nearest its centre, 312 among them, which comes before the repeats
    # nearer the centre are met: the recent share of repeats (1 in 2) counts for them.
    frames = 300 + np.argsort(np.abs(np.arange(30) - 15.0), kind="stable")
    order = BinOrder(frames, np.zeros(30, dtype=np.int64), np.arange(30, dtype=np.int64))
    rule = KeepFrames(order=order, margin=4, on_sweeps=np.ones(400, dtype=bool))
    alternating = np.where(np.arange(400) % 2 == 1, 0.01, 5.0)
    kept = np.flatnonzero(decisions(rule, alternating, np.zeros(400)))
    assert {312, 314, 316, 318} <= set(kept.tolist())
    fresh_before = alternating.copy()
    fresh_before[:300] = 5.0  # no repeats before the bin: no share to count
    assert 312 not in np.flatnonzero(decisions(rule, fresh_before, np.zeros(400))).tolist()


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


def test_after_a_repeat_the_next_frame_is_not_likely_but_kept_once_its_motion_says_it_is_fresh() -> None:
    keeps = KeepFrames().start()
    for i in range(SCALE_EVERY + 1):  # the typical motion: 5.0
        assert keeps(i, i * PERIOD_NS, 5.0, 0.0)
    n = SCALE_EVERY + 1
    assert keeps.likely(n, n * PERIOD_NS)
    assert not keeps(n, n * PERIOD_NS, 0.01, 0.0)  # a repeat: repeats come in runs
    assert not keeps.likely(n + 1, (n + 1) * PERIOD_NS)  # so it is only sampled ...
    assert keeps(n + 1, (n + 1) * PERIOD_NS, 5.0, 0.0)  # ... and kept all the same
    assert keeps.likely(n + 2, (n + 2) * PERIOD_NS)


def test_repeats_at_a_cadence_make_the_frame_where_one_is_due_unlikely_and_decide_nothing() -> None:
    # A 30 Hz grabber of a 25 Hz scanner: every 4th or 5th frame shows the one before again.
    gaps = [4, 5, 5, 4, 5] * 20
    repeats = np.cumsum(gaps) + SCALE_EVERY
    motion = np.full(repeats[-1] + 2, 5.0)
    motion[repeats] = 0.01
    keeps = KeepFrames().start()
    likely, kept = [], []
    for i, m in enumerate(motion):
        likely.append(keeps.likely(i, i * PERIOD_NS))
        kept.append(keeps(i, i * PERIOD_NS, float(m), 0.0))
    likely_at, kept_at = np.array(likely), np.array(kept)
    np.testing.assert_array_equal(kept_at, decisions(KeepFrames(), motion, np.zeros(len(motion))))
    assert not kept_at[repeats].any()
    assert kept_at[repeats + 1].all()
    cadence_known = repeats[CADENCE_OF + 1 :]
    assert not likely_at[cadence_known].any()  # no repeat is resized once the cadence is known
    assert likely_at[cadence_known[0] + 2 : cadence_known[0] + 4].all()  # nor only sampled before one is due
    assert likely_at[repeats[: CADENCE_OF - 1]].all()  # before: a repeat comes unforeseen


def test_repeats_at_irregular_gaps_make_no_frame_unlikely() -> None:
    gaps = [3, 30, 7, 90, 12, 4, 60, 25, 9, 40, 5, 70]
    repeats = np.cumsum(gaps) + SCALE_EVERY
    motion = np.full(repeats[-1] + 50, 5.0)
    motion[repeats] = 0.01
    keeps = KeepFrames().start()
    unlikely = []
    for i, m in enumerate(motion):
        if not keeps.likely(i, i * PERIOD_NS):
            unlikely.append(i)
        keeps(i, i * PERIOD_NS, float(m), 0.0)
    assert unlikely == (repeats + 1).tolist()
