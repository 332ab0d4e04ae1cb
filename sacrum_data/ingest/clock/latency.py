"""How late recorded frame times are, estimated from image motion: the image starts changing when the
probe starts a sweep and stops when it stops; a grabber stamps each frame when it captures it, some
50-200 ms after the scanner formed the image, so the recorded times of those edges are late by that."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sacrum_data.ingest.clock.motion import (
    EDGE_S,
    GRID_S,
    cross_correlation,
    edge_corrections,
    image_signal,
    plateau_centre,
    sweep_signal,
)
from sacrum_data.ingest.clock.result import SyncResult
from sacrum_data.ingest.sweeps import SweepLayout
from sacrum_data.records import Float64Array, Int64Array

MIN_SWEEP_SHARE = 0.5
"""The share of the sweeps whose start and stop the image must show for an estimate."""
MAX_ERROR_MS = 30.0
"""The standard error of the estimate (from the spread of its edges) above which it is not used. On the
45 sidecar subjects of two `paper` cohorts it was 4-17 ms (their errors: 7.5 and 11.3 ms rms, 29 ms at
worst); edges the image does not mark (an image that changes with no sweep) scatter over the 0.4 s
searched."""
NONE_WITHIN_FRAMES = 0.5
"""An estimate within half a frame period of 0 keeps the recorded times: the edges resolve about a frame
each, so the recording is taken to be stamped when its images were formed (a grabber that stamps
acquisition times, images recorded in a bag by their driver) rather than moved by a few ms of noise."""
REACH_S = 0.5
"""How far from the recorded times the images may lie, either way, s."""
LATENCY_GUESS_MS = 120.0
"""What the estimate typically is before it is made (a grabber's 50-200 ms, plus half the scanner's
frame period): the frames a decode keeps are chosen around it (`pipeline._keep_rule`)."""


@dataclass(frozen=True)
class LatencyEstimate:
    """How long before their recorded times the frames' images were formed, and how sure that is."""

    latency_ms: float | None
    """None when the image's motion does not say it clearly enough, or says it is within half a frame of
    none (`note` says which)."""
    n_edges: int
    """The sweep starts and stops it rests on."""
    error_ms: float
    """Standard error of the estimate (that of the edges' median, from their median absolute deviation)."""
    note: str


def estimate_latency(sync: SyncResult, motion: Float64Array, layout: SweepLayout) -> LatencyEstimate:
    """How late a recorded clock's frame times are where the image starts and stops changing.

    First the lag at which the image's motion best matches the sweeps, within `REACH_S` (`coarse_lag_ns`):
    the edges are searched around the times it gives, so that a pause shorter than the latency does not
    put a sweep's edge on the motion of the probe landing or lifting. Then the lag of every sweep's start
    and stop there (`edge_corrections`, its threshold bias taken out), and the mean of their middle
    half; the latency is the two lags together: the grabber's latency plus how long the scanner's image
    had been on screen when it was grabbed (half the scanner's frame period on average). Any constant
    offset of the grabber's clock from the robot's is in it too. Each edge is good to about a frame
    (30-65 ms median absolute deviation on `paper`); the mean of the middle half of 18-22 edges to
    7.5-11.3 ms rms on two `paper` cohorts (`bench/latency_accuracy.py`).

    Args:
        sync: a clock from recorded times.
        motion: (N,) each frame's change from the one before, as decoded.
        layout: the sweeps, on the robot clock.
    """
    coarse_ns = coarse_lag_ns(sync.frame_time_ns, motion, layout)
    _, lags_ns = edge_corrections(sync.frame_time_ns - coarse_ns, motion, layout)
    lags_ms = (lags_ns + coarse_ns) * 1e-6
    n = len(lags_ms)
    needed = 2 * max(2, int(np.ceil(MIN_SWEEP_SHARE * len(layout.sweeps))))
    if n < needed:
        return LatencyEstimate(
            None,
            n,
            np.inf,
            f"latency not estimated: the image starts and stops changing clearly at {n // 2} of "
            f"{len(layout.sweeps)} sweeps (video_latency_ms sets it)",
        )
    error = 1.2533 * 1.4826 * float(np.median(np.abs(lags_ms - np.median(lags_ms)))) / np.sqrt(n)
    quarter = n // 4
    latency = float(np.sort(lags_ms)[quarter : n - quarter].mean())
    if error > MAX_ERROR_MS:
        return LatencyEstimate(
            None,
            n,
            error,
            f"latency not estimated: the image's motion puts it at {latency:.0f} +- {error:.0f} ms "
            f"over {n} sweep starts and stops, too loose (video_latency_ms sets it)",
        )
    frame_ms = float(np.median(np.diff(sync.frame_time_ns))) * 1e-6 if len(sync.frame_time_ns) > 1 else 0.0
    if abs(latency) < NONE_WITHIN_FRAMES * frame_ms:
        return LatencyEstimate(
            None,
            n,
            error,
            f"no latency taken out: the image's motion at {n} sweep starts and stops puts the images "
            f"{latency:.0f} +- {error:.0f} ms before their recorded times, within half a frame of none",
        )
    return LatencyEstimate(
        latency,
        n,
        error,
        f"frames acquired {latency:.0f} +- {error:.0f} ms before their recorded times, from the image's "
        f"motion at {n} sweep starts and stops (video_latency_ms sets it instead)",
    )


def coarse_lag_ns(frame_time_ns: Int64Array, motion: Float64Array, layout: SweepLayout) -> int:
    """The lag within `REACH_S` at which the image's motion on the frames' times best matches the probe
    sweeping (the middle of the best scores: the image may change while the probe lands and lifts too,
    which widens its boxes on both sides). Good to a few tens of ms: where the edges are looked for."""
    t0 = layout.sweeps[0].start_ns - round(2 * EDGE_S * 1e9)
    after = frame_time_ns >= t0
    if after.sum() < 2:
        return 0
    image = image_signal(((frame_time_ns[after] - t0) * 1e-9).astype(np.float64), motion[after])
    robot = sweep_signal(layout, t0)
    # Entry j of the full correlation pairs image[i + k] with robot[i], k = j - (len(robot) - 1): an
    # image k grid steps late.
    corr = cross_correlation(image, robot)
    if not corr.size:
        return 0
    reach = round(REACH_S / GRID_S)
    lags = np.arange(-reach, reach + 1)
    index = lags + len(robot) - 1
    inside = (index >= 0) & (index < len(corr))
    scores = np.where(inside, corr[np.clip(index, 0, len(corr) - 1)], -np.inf)
    return round(plateau_centre(lags, scores) * GRID_S * 1e9)
