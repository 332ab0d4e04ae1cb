"""The clock estimated from image motion: moving images while the probe sweeps, still ones in the pauses
and in the air, matched against the sweeps; pinned at the sweeps' edges."""

from __future__ import annotations

import numpy as np

from sacrum_data.errors import SyncError
from sacrum_data.ingest.clock.anchors import find_anchors
from sacrum_data.ingest.clock.anchors import frame_times as anchor_frame_times
from sacrum_data.ingest.clock.bursts import find_bursts, restore_dropped_frames
from sacrum_data.ingest.clock.result import SyncConfig, SyncMethod, SyncResult, clock_offset
from sacrum_data.ingest.sweeps import SweepLayout
from sacrum_data.records import BoolArray, Float64Array, Int64Array, PoseTrack

GRID_S = 0.005
"""Resolution of the motion signals that are correlated (5 ms, a sixth of a frame at 30 fps)."""
EDGE_S = 2.0
"""Margin of the robot's signal before the first sweep and after the last, s."""
LOCAL_SEARCH_S = 0.5
"""How far each sweep's own offset may lie from the global one, s."""
MIN_EDGES = 6
"""Sweep starts and stops found from the image's motion below which the coarse estimate is kept."""


def sync_from_motion(
    pts_ns: Int64Array,
    motion: Float64Array,
    layout: SweepLayout,
    config: SyncConfig,
    shift_px: Float64Array | None = None,
    track: PoseTrack | None = None,
) -> SyncResult:
    """Estimate frame times by matching image motion to the sweeps: moving images while sweeping, still ones
    in the pauses and in the air.

    With the in-plane shifts and the pose track, the clock is pinned at every sweep's start and stop where
    the image's slide matches the probe's travel (`find_anchors`); otherwise where the image starts and
    stops changing (`edge_corrections`).

    Raises:
        SyncError: if the match is ambiguous or weak and low confidence is not accepted.
    """
    notes: list[str] = []
    recorded_pts_ns = pts_ns
    if shift_px is not None:
        pts_ns, n_missing = restore_dropped_frames(pts_ns, shift_px)
        if n_missing:
            notes.append(
                f"{n_missing} frames dropped by the grabber found from image shifts and put back in time"
            )
    video_s = (pts_ns - pts_ns[0]) * 1e-9
    image = image_signal(video_s, motion)
    # Twice the margin before the first sweep: the robot's signal must start before any image lag.
    robot_t0 = layout.sweeps[0].start_ns - int(2 * EDGE_S * 1e9)
    robot = sweep_signal(layout, robot_t0)
    lag, ratio = _best_lag(image, robot)
    offset_s = lag * GRID_S + robot_t0 * 1e-9 - pts_ns[0] * 1e-9
    confidence = _overlap_correlation(image, robot, lag)
    notes.append(f"image-motion match: correlation {confidence:.2f}, next-best peak {ratio:.0%} of the best")
    # Shifting by one sweep period still overlaps all sweeps but one, so a true match's runner-up is
    # about (n - 1) / n of it; ambiguity shows as a runner-up closer than half a sweep's share.
    ambiguous = ratio > 1.0 - 0.5 / len(layout.sweeps)
    if (confidence < config.min_confidence or ambiguous) and not config.accept_low_confidence:
        raise SyncError(
            f"Could not time the video from image motion (correlation {confidence:.2f}, next-best peak "
            f"{ratio:.0%} of the best). Provide <video>.timestamps.csv or video_start_ns in session.yaml, "
            "or pass --accept-sync to use the estimate anyway."
        )
    local = _local_offsets(image, robot, lag, layout, robot_t0, pts_ns[0])
    times_s, offsets_s = local if local[0].size else (np.array([0.0]), np.array([offset_s]))
    coarse = np.round(pts_ns + np.interp(pts_ns * 1e-9, times_s, offsets_s) * 1e9).astype(np.int64)
    pinned = _pin_at_edges(recorded_pts_ns, pts_ns, coarse, motion, layout, shift_px, track)
    by_slide = False
    if pinned is None:
        frame_time = coarse
    else:
        frame_time, times_s, offsets_s, note, by_slide = pinned
        notes.append(note)
    residual = _line_residual_ms(times_s, offsets_s)
    notes.append(f"per-sweep offsets span {np.ptp(offsets_s) * 1e3:.0f} ms (drops or drift)")
    frame, offset = clock_offset(recorded_pts_ns, frame_time, layout)
    return SyncResult(
        SyncMethod.IMAGE_MOTION, frame_time, offset, frame, residual, confidence, tuple(notes), by_slide
    )


def image_delay_ms(recorded: SyncResult, estimated: SyncResult, layout: SweepLayout) -> float | None:
    """How long before their recorded times the frames' images were acquired, by an image-motion estimate.

    The median, over the frames inside sweeps, of recorded minus estimated time: the grabber's latency
    plus how long the scanner's image had been on screen (half its frame period on average). None when
    the estimate was not pinned by the image's slide (the motion edges are good to a frame, not better).
    """
    if not estimated.pinned_by_slide:
        return None
    inside = np.zeros(len(estimated.frame_time_ns), dtype=bool)
    for sweep in layout.sweeps:
        inside |= (estimated.frame_time_ns >= sweep.start_ns) & (estimated.frame_time_ns <= sweep.end_ns)
    if not inside.any():
        return None
    return float(np.median(recorded.frame_time_ns[inside] - estimated.frame_time_ns[inside])) * 1e-6


def _pin_at_edges(
    recorded_pts_ns: Int64Array,
    pts_ns: Int64Array,
    coarse: Int64Array,
    motion: Float64Array,
    layout: SweepLayout,
    shift_px: Float64Array | None,
    track: PoseTrack | None,
) -> tuple[Int64Array, Float64Array, Float64Array, str, bool] | None:
    """Frame times pinned at the sweeps' starts and stops, the (times, offsets) in s they rest on, a note
    and whether the image's slide pinned them.

    The box correlation finds only the neighbourhood, biased by the image changing while the probe
    lands and lifts. Where the image slides with the probe, the slide pins the clock (`find_anchors`);
    otherwise the image starting and stopping to change does, to about a frame (`edge_corrections`).
    """
    if shift_px is not None and track is not None:
        # On the recorded times: anchors measure what the grabber lost between them, bursts say where.
        lag = (coarse - recorded_pts_ns).astype(np.float64)
        anchors = find_anchors(recorded_pts_ns, shift_px, track, layout, lag)
        if len(anchors.time_ns) >= len(layout.sweeps):
            frame_time = anchor_frame_times(recorded_pts_ns, anchors, find_bursts(shift_px))
            note = (
                f"pinned at {len(anchors.time_ns)} sweep starts and stops where the image's slide "
                f"matches the probe's travel ({anchors.n_rejected} without a clear match)"
            )
            return frame_time, anchors.time_ns * 1e-9, anchors.lag_ns * 1e-9, note, True
    centres, corrections = edge_corrections(coarse, motion, layout)
    if len(centres) < MIN_EDGES:
        return None
    frame_time = coarse - np.round(np.interp(coarse, centres, corrections)).astype(np.int64)
    offsets_s = np.interp(centres, coarse, frame_time - pts_ns) * 1e-9
    return (
        frame_time,
        centres * 1e-9,
        offsets_s,
        f"refined at the starts and stops of {len(centres) // 2} sweeps",
        False,
    )


def edge_corrections(
    frame_time_ns: Int64Array, motion: Float64Array, layout: SweepLayout, *, search_s: float = 0.4
) -> tuple[Float64Array, Float64Array]:
    """How late the frames' times are, at each sweep's start and stop.

    The image starts changing when the probe starts moving and stops when it stops. The two signals'
    thresholds differ, which delays a start and advances a stop by the same amount: that bias is the
    median half-difference of the start and stop lags over all sweeps, and is taken out of both. A
    frame's motion is its change since the frame before, so its onset lies half a frame earlier, and
    the first still frame's stop a frame and a half earlier. Dropped frames inside a sweep make its
    stop later than its start; the lag is interpolated linearly between them.

    Returns:
        Robot-clock times of the sweeps' starts and stops (2K,), increasing, and the lag of the frame
        times there (2K,), ns.
    """
    smooth = median_of_5(motion.astype(np.float64))
    low, high = np.percentile(smooth, [10, 90])
    moving = smooth > low + 0.5 * (high - low)
    steady = _holds(moving, 3)
    # The probe dwells still after each sweep: a stop lasts, a dark stretch mid-sweep rarely does.
    still = _holds(~moving, 8)
    period = float(np.median(np.diff(frame_time_ns)))
    reach = int(search_s * 1e9)
    edges = []
    for sweep in layout.sweeps:
        start = _first_in(frame_time_ns, steady, sweep.start_ns, reach, reach)
        # Frames dropped inside the sweep make a constant-rate video's frames early: the stop shows
        # up to a second early (a burst of 30 frames).
        stop = _first_in(frame_time_ns, still, sweep.end_ns, int(1e9), reach)
        if start is not None and stop is not None:
            lag_start = start - 0.5 * period - sweep.start_ns
            lag_stop = stop - 1.5 * period - sweep.end_ns
            edges.append((sweep.start_ns, sweep.end_ns, lag_start, lag_stop))
    if not edges:
        return np.array([]), np.array([])
    bias = float(np.median([(a - b) / 2 for _, _, a, b in edges]))
    times = np.array([t for s, e, _, _ in edges for t in (s, e)], dtype=np.float64)
    lags = np.array([lag for _, _, a, b in edges for lag in (a - bias, b + bias)])
    return times, lags


def _holds(state: BoolArray, frames: int) -> BoolArray:
    """Where `state` is true for this and the next `frames - 1` frames."""
    held = state.copy()
    for k in range(1, frames):
        held[:-k] &= state[k:]
        held[-k:] = False
    return held


def _first_in(
    times: Int64Array, state: BoolArray, around_ns: int, before_ns: int, after_ns: int
) -> float | None:
    """Time of the first frame near `around_ns` where `state` begins (None if it holds throughout)."""
    near = np.flatnonzero((times >= around_ns - before_ns) & (times <= around_ns + after_ns))
    if near.size == 0 or state[near[0]]:
        return None
    hits = near[state[near]]
    return float(times[hits[0]]) if hits.size else None


def image_signal(video_s: Float64Array, motion: Float64Array) -> Float64Array:
    """Image motion on the uniform grid, robustly normalised; duplicate frames filtered out."""
    smooth = median_of_5(motion.astype(np.float64))
    low, high = np.percentile(smooth, [10, 90])
    level = np.clip((smooth - low) / max(high - low, 1e-9), 0.0, 1.0)
    grid = np.arange(0.0, video_s[-1], GRID_S)
    index = np.clip(np.searchsorted(video_s, grid, side="right") - 1, 0, len(level) - 1)
    signal: Float64Array = level[index]
    return signal - float(signal.mean())


def sweep_signal(layout: SweepLayout, t0_ns: int) -> Float64Array:
    """1 while the probe sweeps, 0 otherwise, on the grid from `t0_ns`."""
    end_s = (layout.sweeps[-1].end_ns - t0_ns) * 1e-9 + 2 * EDGE_S
    grid = np.arange(0.0, end_s, GRID_S)
    signal: Float64Array = np.zeros_like(grid)
    for sweep in layout.sweeps:
        signal[(grid >= (sweep.start_ns - t0_ns) * 1e-9) & (grid <= (sweep.end_ns - t0_ns) * 1e-9)] = 1.0
    return signal - float(signal.mean())


def _best_lag(image: Float64Array, robot: Float64Array) -> tuple[int, float]:
    """Lag (grid steps) of the robot signal into the image signal, and the next-best peak's ratio."""
    corr = cross_correlation(image, robot)
    lags = np.arange(-len(robot) + 1, len(image))
    best = int(np.argmax(corr))
    away = np.abs(lags - lags[best]) > EDGE_S / GRID_S
    second = float(corr[away].max()) if away.any() else 0.0
    near = np.abs(lags - lags[best]) <= EDGE_S / GRID_S
    centre = plateau_centre(lags[near], corr[near])
    return -round(centre), max(second, 0.0) / max(float(corr[best]), 1e-12)


def median_of_5(values: Float64Array) -> Float64Array:
    """Running median of 5 values, the ends repeated: `scipy.ndimage.median_filter(values, 5,
    mode="nearest")`, value for value, without importing scipy.ndimage in every ingest process."""
    window = np.lib.stride_tricks.sliding_window_view(np.pad(values, 2, mode="edge"), 5)
    smooth: Float64Array = np.median(window, axis=1)
    return smooth


def cross_correlation(a: Float64Array, b: Float64Array) -> Float64Array:
    """Full cross-correlation of `a` with `b` through the FFT: `scipy.signal.correlate(a, b, "full",
    "fft")` bit for bit (numpy's FFT is the same pocketfft as scipy's, on transforms of the same
    lengths), without importing scipy.signal or scipy.fft (0.3-0.5 s of an ingest process's start)."""
    if a.size == 0 or b.size == 0:
        return np.array([])
    if a.size == 1 or b.size == 1:
        return a * b[::-1]
    n = a.size + b.size - 1
    size = next_fast_len(n)
    spectrum = np.fft.rfft(a, size) * np.fft.rfft(b[::-1], size)
    full: Float64Array = np.fft.irfft(spectrum, size)[:n].copy()
    return full


def next_fast_len(n: int) -> int:
    """The smallest 2^i 3^j 5^k >= n: `scipy.fft.next_fast_len(n, real=True)`."""
    best = 1 << max(0, (n - 1).bit_length())
    fives = 1
    while fives < best:
        threes = fives
        while threes < best:
            length = threes << max(0, (-(-n // threes) - 1).bit_length())
            best = min(best, length)
            threes *= 3
        fives *= 5
    return best


def _overlap_correlation(image: Float64Array, robot: Float64Array, lag: int) -> float:
    """Pearson correlation of the two signals where they overlap at `lag`."""
    start = max(0, -lag)
    a = image[start:]
    b = robot[start + lag : start + lag + len(a)]
    a = a[: len(b)]
    if len(a) < 10 or a.std() == 0 or b.std() == 0:
        return 0.0
    return float(np.corrcoef(a, b)[0, 1])


def _local_offsets(
    image: Float64Array, robot: Float64Array, lag: int, layout: SweepLayout, robot_t0: int, pts0_ns: int
) -> tuple[Float64Array, Float64Array]:
    """Per-sweep refinement around the global lag: (video time of each sweep's centre, its offset) in s."""
    reach = int(LOCAL_SEARCH_S / GRID_S)
    times, offsets = [], []
    for sweep in layout.sweeps:
        a = max(int(((sweep.start_ns - robot_t0) * 1e-9 - EDGE_S) / GRID_S), 0)
        b = min(int(((sweep.end_ns - robot_t0) * 1e-9 + EDGE_S) / GRID_S), len(robot))
        shifts = np.arange(-reach, reach + 1)
        scores = np.array([_window_score(image, robot, a, b, lag + int(d)) for d in shifts])
        if not np.isfinite(scores).any():
            continue
        d_best = plateau_centre(shifts, scores)
        offset_s = (lag + d_best) * GRID_S + robot_t0 * 1e-9 - pts0_ns * 1e-9
        centre_robot_s = (sweep.start_ns + sweep.end_ns) / 2 * 1e-9
        times.append(centre_robot_s - offset_s)
        offsets.append(offset_s)
    return np.array(times), np.array(offsets)


def _window_score(image: Float64Array, robot: Float64Array, a: int, b: int, lag: int) -> float:
    """Mean product of the robot window [a, b) and the image signal it falls on at `lag`."""
    lo, hi = max(a, lag), min(b, lag + len(image))
    if hi - lo < (b - a) // 2:
        return -np.inf
    window = robot[lo:hi] - robot[lo:hi].mean()
    piece = image[lo - lag : hi - lag]
    return float(np.dot(piece - piece.mean(), window)) / (hi - lo)


def plateau_centre(shifts: Int64Array, scores: Float64Array) -> float:
    """The middle of the best scores: correlating boxes of unequal width peaks in a plateau, not a point."""
    best = np.nanmax(scores)
    top = shifts[scores >= best - 1e-6 * abs(best)]
    return float(top.mean())


def _line_residual_ms(times_s: Float64Array, offsets_s: Float64Array) -> float:
    if len(times_s) < 3:
        return 0.0
    fit = np.polyval(np.polyfit(times_s, offsets_s, 1), times_s)
    return float(np.sqrt(np.mean((offsets_s - fit) ** 2)) * 1e3)
