"""Clock anchors at sweep edges: the lag between them."""

from __future__ import annotations

import numpy as np

from sacrum_data.anchors import ClockAnchors, frame_times

PERIOD = 33_333_333


def _anchors(pts_at: list[int], lags: list[int]) -> ClockAnchors:
    lag = np.array(lags, dtype=np.float64)
    return ClockAnchors(np.array(pts_at, dtype=np.float64) + lag, lag, np.ones(len(lags)), 0)


def test_a_burst_between_two_anchors_is_a_step_where_the_image_jumped() -> None:
    pts = np.arange(400, dtype=np.int64) * PERIOD
    anchors = _anchors([50 * PERIOD, 250 * PERIOD], [1_000_000, 1_000_000 + 12 * PERIOD])
    missing = np.zeros(400, dtype=np.int64)
    missing[150] = 12
    lag = frame_times(pts, anchors, missing) - pts
    assert np.allclose(lag[51:150], 1_000_000, atol=1)
    assert np.allclose(lag[150:250], 1_000_000 + 12 * PERIOD, atol=1)
    assert np.allclose(lag[:50], 1_000_000, atol=1)  # held beyond the anchors
    assert np.allclose(lag[260:], 1_000_000 + 12 * PERIOD, atol=1)


def test_single_drops_spread_between_anchors_and_a_false_jump_is_ignored() -> None:
    pts = np.arange(400, dtype=np.int64) * PERIOD
    anchors = _anchors([50 * PERIOD, 250 * PERIOD], [0, 2 * PERIOD])
    missing = np.zeros(400, dtype=np.int64)
    missing[150] = 8  # the probe landing, not frames lost: the anchors saw two frames lost, not eight
    lag = frame_times(pts, anchors, missing) - pts
    assert np.allclose(lag[150], PERIOD, atol=2)
    assert np.all(np.diff(lag[50:251]) >= -1)
