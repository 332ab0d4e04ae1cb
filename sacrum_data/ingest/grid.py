"""The grid: frames placed on sweeps and segments, and the frames chosen for every bin (pure geometry)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sacrum_data.errors import GridError
from sacrum_data.ingest.settings import Sampling
from sacrum_data.ingest.sweeps import SweepLayout
from sacrum_data.records import BoolArray, Float64Array, Int64Array

__all__ = [
    "REACH_SEGMENTS",
    "BinOrder",
    "BinSelection",
    "FramePlacement",
    "GridConfig",
    "Sampling",
    "bin_order",
    "place_frames",
    "select_bin_frames",
]


@dataclass(frozen=True)
class GridConfig:
    """How sweeps are cut into segments and bins filled."""

    cols: int = 15
    """Segments of equal length per sweep."""
    frames_per_bin: int = 5
    sampling: Sampling = Sampling.NEAREST
    allow_repeat: bool = False
    """Fill a bin that stays short (too few frames within reach, or in it with strict_bins) by
    repeating its frames (flagged) instead of failing."""
    strict_bins: bool = False
    """Take a bin's frames from the bin alone, never from past its edges."""


REACH_SEGMENTS = 0.5
"""How far past its edges a bin short of distinct frames takes the nearest ones, in segments: at most
to the neighbouring bin's centre, so a borrowed frame is never a whole bin away."""


@dataclass(frozen=True)
class FramePlacement:
    """Where each frame lies on the grid; arrays of shape (N,), -1 / NaN off the sweeps."""

    row: Int64Array
    col: Int64Array
    arc_mm: Float64Array
    """Distance along the sweep's own path from its column-0 end."""


@dataclass(frozen=True)
class BinSelection:
    """The frames chosen for every bin; arrays of shape (rows, cols[, k])."""

    frame: Int64Array
    """Indices into the frame arrays, (rows, cols, k)."""
    distance_mm: Float64Array
    """Distance of each chosen frame from the segment centre along the path, (rows, cols, k)."""
    n_candidates: Int64Array
    """Distinct frames placed in the bin, (rows, cols)."""
    repeated: BoolArray
    """The bin holds a frame more than once (allow_repeat) or a frame taken for a repeat of the one
    before it (a bin short of distinct frames), (rows, cols)."""
    center_mm: Float64Array
    """Centre of each segment on its sweep's path, (rows, cols, 3)."""
    n_outside: Int64Array
    """Chosen frames (slots) placed in another bin of the sweep, past this one's edge, (rows, cols)."""
    outside_mm: Float64Array
    """How far the furthest of them lies past the bin's edge along the path, 0.0 if none, (rows, cols)."""


def place_frames(
    layout: SweepLayout, time_ns: Int64Array, position_mm: Float64Array, valid: BoolArray, cols: int
) -> FramePlacement:
    """Assign frames (N,) to the sweep whose motion window holds them and to a segment along its path."""
    n = len(time_ns)
    row = np.full(n, -1, dtype=np.int64)
    col = np.full(n, -1, dtype=np.int64)
    arc = np.full(n, np.nan)
    along = layout.oriented_along_mm(position_mm)
    for sweep in layout.sweeps:
        inside = valid & (time_ns >= sweep.start_ns) & (time_ns <= sweep.end_ns)
        s = sweep.arc_length_mm(along[inside])
        row[inside] = sweep.row
        arc[inside] = s
        col[inside] = np.clip(np.floor(cols * s / sweep.length_mm), 0, cols - 1).astype(np.int64)
    return FramePlacement(row, col, arc)


def select_bin_frames(
    layout: SweepLayout,
    placement: FramePlacement,
    distinct: BoolArray,
    config: GridConfig,
    subject: str,
    *,
    repeats: BoolArray | None = None,
) -> BinSelection:
    """Choose `frames_per_bin` frames per bin among the distinct frames placed in it.

    A bin with fewer takes, as the authors did, the distinct frames of its sweep nearest its centre,
    some of them past its edges (at most REACH_SEGMENTS; counted in `n_outside` and `outside_mm`); such
    a frame may then also be stored in the neighbouring bin. `strict_bins` keeps to the bin's own frames.
    A bin still short then takes the frames nearest its centre among those and the `repeats` within
    reach (frames that look like a repeat of the one before, which the authors' rule did not tell
    apart: a probe that has lost contact shows the same dark image frame after frame); it is flagged
    `repeated`.

    Raises:
        GridError: if a bin has fewer frames within reach than needed and repeats are not allowed (or
            none at all); the message names the subject and every short bin.
    """
    rows, cols, k = len(layout.sweeps), config.cols, config.frames_per_bin
    frame = np.zeros((rows, cols, k), dtype=np.int64)
    distance = np.zeros((rows, cols, k))
    n_candidates, n_outside = np.zeros((2, rows, cols), dtype=np.int64)
    outside_mm = np.zeros((rows, cols))
    center = np.zeros((rows, cols, 3))
    short: list[str] = []
    takeable = None if config.strict_bins else repeats  # the repeats a short bin may take
    for sweep in layout.sweeps:
        r, seg = sweep.row, sweep.length_mm / cols
        centres = (np.arange(cols, dtype=np.float64) + 0.5) * seg
        center[r] = sweep.position_at_arc_mm(centres)
        on_row = np.flatnonzero((placement.row == r) & distinct)
        repeats_on_row = np.flatnonzero((placement.row == r) & takeable) if takeable is not None else None
        for c in range(cols):
            idx, sampling = _pool(placement, on_row, c, seg, config)
            n_candidates[r, c] = np.count_nonzero(placement.col[on_row] == c)
            if len(idx) < k and repeats_on_row is not None:  # the authors' rule: nearest, repeats too
                idx = np.sort(np.concatenate([idx, _within_reach(placement, repeats_on_row, c, seg)]))
            if len(idx) == 0 or (len(idx) < k and not config.allow_repeat):
                short.append(f"({r},{c}): {len(idx)}")
                continue
            frame[r, c] = idx[_choose(placement.arc_mm[idx], centres[c], seg, k, sampling)]
            arcs, outside = placement.arc_mm[frame[r, c]], placement.col[frame[r, c]] != c
            distance[r, c] = np.abs(arcs - centres[c])
            n_outside[r, c] = np.count_nonzero(outside)
            past = np.maximum(c * seg - arcs, arcs - (c + 1) * seg)
            outside_mm[r, c] = max(0.0, float(past[outside].max(initial=0.0)))
    if short:
        raise GridError(_short_message(subject, k, short, config, takeable is not None))
    repeated = (np.diff(np.sort(frame, axis=2), axis=2) == 0).any(axis=2)
    if takeable is not None:
        repeated |= takeable[frame].any(axis=2)
    return BinSelection(frame, distance, n_candidates, repeated, center, n_outside, outside_mm)


@dataclass(frozen=True)
class BinOrder:
    """Every bin's frames in the order its choice takes them, nearest its centre first: its own frames,
    then those of its sweep within reach past its edges; (E,) entries, a frame in up to 3 bins."""

    frame: Int64Array
    bin: Int64Array
    """Row-major bin number, row * cols + col."""
    rank: Int64Array
    """Position in its bin's order, from 0."""


def bin_order(layout: SweepLayout, placement: FramePlacement, valid: BoolArray, cols: int) -> BinOrder:
    """The order in which `select_bin_frames` (nearest sampling) takes each bin's frames among `valid`
    ones when every frame is distinct; skipping the repeats, a bin takes the first k distinct of it."""
    frames: list[Int64Array] = []
    bins: list[Int64Array] = []
    ranks: list[Int64Array] = []
    for sweep in layout.sweeps:
        r, seg = sweep.row, sweep.length_mm / cols
        on_row = np.flatnonzero((placement.row == r) & valid)
        for c in range(cols):
            centre = (c + 0.5) * seg
            reach = _within_reach(placement, on_row, c, seg)
            own = placement.col[reach] == c
            order = np.concatenate(
                [
                    f[np.argsort(np.abs(placement.arc_mm[f] - centre), kind="stable")]
                    for f in (reach[own], reach[~own])
                ]
            )
            frames.append(order)
            bins.append(np.full(len(order), r * cols + c, dtype=np.int64))
            ranks.append(np.arange(len(order), dtype=np.int64))
    empty = np.empty(0, dtype=np.int64)
    return BinOrder(*(np.concatenate(a) if a else empty for a in (frames, bins, ranks)))


def _pool(
    placement: FramePlacement, on_row: Int64Array, col: int, segment_mm: float, config: GridConfig
) -> tuple[Int64Array, Sampling]:
    """The distinct frames (indices) bin `col` chooses from, and how: its own when it has enough (or
    with strict_bins), else the nearest of its sweep's within reach, by distance to its centre."""
    own = on_row[placement.col[on_row] == col]
    if len(own) >= config.frames_per_bin or config.strict_bins:
        return own, config.sampling
    return _within_reach(placement, on_row, col, segment_mm), Sampling.NEAREST


def _within_reach(placement: FramePlacement, frames: Int64Array, col: int, segment_mm: float) -> Int64Array:
    """Those of `frames` (indices, on one sweep) within REACH_SEGMENTS of bin `col`'s edges."""
    arc = placement.arc_mm[frames]
    low, high = (col - REACH_SEGMENTS) * segment_mm, (col + 1 + REACH_SEGMENTS) * segment_mm
    return frames[(arc >= low) & (arc <= high)]


def _short_message(subject: str, k: int, short: list[str], config: GridConfig, with_repeats: bool) -> str:
    """What a grid with bins short of frames says: which bins, and what would fill them (`with_repeats`:
    the frames that look like repeats were counted)."""
    reach = "" if config.strict_bins else f" within {REACH_SEGMENTS:g} segment of their edges"
    if with_repeats:
        reach += ", repeats included"
    if config.allow_repeat:
        what, advice = "no distinct frame", "Sweep slower, or look for a gap in the poses or the video"
    else:
        what, advice = (
            f"fewer than {k} {'' if with_repeats else 'distinct '}frames",
            "Sweep slower or pass --allow-repeat to repeat frames",
        )
    if config.strict_bins:
        advice += (
            " (or leave out --strict-bins: by default a short bin takes the nearest frames past its edges)"
        )
    return (
        f"Subject '{subject}': {len(short)} bins have {what}{reach} (row,col: count) "
        f"{', '.join(short)}. {advice}."
    )


def _choose(
    arc_mm: Float64Array, centre_mm: float, segment_mm: float, k: int, sampling: Sampling
) -> Int64Array:
    """Positions into `arc_mm` of the k chosen frames, in order along the path (cycled if fewer)."""
    if sampling == Sampling.NEAREST or len(arc_mm) <= k:
        order = np.argsort(np.abs(arc_mm - centre_mm), kind="stable")[:k]
    else:
        targets = centre_mm + (np.arange(k) + 0.5 - k / 2) * segment_mm / k
        order = _nearest_distinct(arc_mm, targets)
    order = order[np.argsort(arc_mm[order], kind="stable")]
    return np.resize(order, k).astype(np.int64)


def _nearest_distinct(arc_mm: Float64Array, targets: Float64Array) -> Int64Array:
    """For each target the nearest candidate not taken yet (greedy, in target order)."""
    taken: list[int] = []
    for target in targets:
        distance = np.abs(arc_mm - target)
        distance[taken] = np.inf
        taken.append(int(np.argmin(distance)))
    return np.array(taken, dtype=np.int64)
