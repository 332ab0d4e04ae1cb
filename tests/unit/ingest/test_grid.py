"""The grid stage: frames placed on sweeps and segments, and the frames chosen for every bin."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sacrum_data.errors import GridError
from sacrum_data.ingest.grid import (
    REACH_SEGMENTS,
    BinSelection,
    FramePlacement,
    GridConfig,
    Sampling,
    bin_order,
    place_frames,
    select_bin_frames,
)
from sacrum_data.ingest.session import SessionSettings
from sacrum_data.ingest.settings import IngestConfig, resolve
from sacrum_data.ingest.sweeps import Sweep, SweepLayout

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]

UP = np.array([0.0, 0.0, 1.0])
NS_PER_S = 1_000_000_000
START_NS = 1_700_000_000 * NS_PER_S


@dataclass(frozen=True)
class Axes:
    """The scan axes of a layout and the side column 0 lies on."""

    scan: FloatArray
    lateral: FloatArray
    col0_sign: float

    @classmethod
    def turned(cls, angle_rad: float, col0_sign: float) -> Axes:
        scan = np.array([np.cos(angle_rad), np.sin(angle_rad), 0.0])
        return cls(scan, np.cross(UP, scan), col0_sign)


def make_sweep(
    axes: Axes,
    row: int,
    time_ns: tuple[int, int],
    along_mm: tuple[float, float],
    lateral_mm: float,
    *,
    bump_mm: float = 0.0,
    reversed_: bool = False,
) -> Sweep:
    """A sweep from oriented scan-axis coordinate along_mm[0] (column 0) to along_mm[1], over a bump
    of `bump_mm` (0: straight), its path parameterised from the column-0 end as `find_sweeps` does."""
    along = np.linspace(along_mm[0], along_mm[1], 41)
    height = bump_mm * np.sin(np.pi * (along - along_mm[0]) / (along_mm[1] - along_mm[0]))
    path = axes.col0_sign * along[:, None] * axes.scan + lateral_mm * axes.lateral + height[:, None] * UP
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    return Sweep(row, time_ns[0], time_ns[1], lateral_mm, float(arc[-1]), reversed_, along, arc, path)


def make_layout(axes: Axes, sweeps: list[Sweep]) -> SweepLayout:
    return SweepLayout(tuple(sweeps), axes.scan, axes.lateral, UP, axes.col0_sign)


def point_on(sweep: Sweep, along_mm: FloatArray) -> FloatArray:
    """Points (N, 3) on the sweep's path at oriented scan-axis coordinates `along_mm` (N,)."""
    return np.stack([np.interp(along_mm, sweep.path_along_mm, sweep.path_mm[:, k]) for k in range(3)], axis=1)


# --- every pose of a sweep falls in exactly one bin -------------------------------------------------


@dataclass(frozen=True)
class Scene:
    """A layout and frames on it, with the sweep (-1: none) and arc length each frame must get."""

    layout: SweepLayout
    cols: int
    time_ns: IntArray
    position_mm: FloatArray
    valid: BoolArray
    expected_row: IntArray
    expected_arc_mm: FloatArray


@st.composite
def scenes(draw: st.DrawFn) -> Scene:
    axes = Axes.turned(draw(st.floats(0.0, 2 * np.pi)), draw(st.sampled_from([1.0, -1.0])))
    n_sweeps = draw(st.integers(1, 5))
    fraction = st.one_of(st.sampled_from([0.0, 1.0]), st.floats(0.0, 1.0))
    sweeps: list[Sweep] = []
    times: list[int] = []
    points: list[FloatArray] = []
    valid: list[bool] = []
    rows: list[int] = []
    arcs: list[float] = []

    def add_outside(t_ns: int) -> None:
        times.append(t_ns)
        points.append(np.array([draw(st.floats(-300, 300)), draw(st.floats(-300, 300)), 40.0]))
        valid.append(draw(st.booleans()))
        rows.append(-1)
        arcs.append(np.nan)

    t = START_NS
    for row in range(n_sweeps):
        start = t
        end = start + draw(st.integers(NS_PER_S // 2, 30 * NS_PER_S))
        along0 = draw(st.floats(-200.0, 200.0))
        reverse = draw(st.booleans())
        sweep = make_sweep(
            axes,
            row,
            (start, end),
            (along0, along0 + draw(st.floats(10.0, 300.0))),
            20.0 * row,
            bump_mm=draw(st.floats(0.0, 20.0)),
            reversed_=reverse,
        )
        sweeps.append(sweep)
        for u, ok in draw(st.lists(st.tuples(fraction, st.booleans()), max_size=25)):
            # A reversed sweep runs from the last column towards column 0 as time goes on.
            along = sweep.path_along_mm[0] + (1.0 - u if reverse else u) * (
                sweep.path_along_mm[-1] - sweep.path_along_mm[0]
            )
            times.append(start + round(u * (end - start)))
            points.append(point_on(sweep, np.array([along]))[0])
            valid.append(ok)
            rows.append(row if ok else -1)
            arcs.append(float(np.interp(along, sweep.path_along_mm, sweep.path_arc_mm)) if ok else np.nan)
        gap = draw(st.integers(2, 5 * NS_PER_S))
        for v in draw(st.lists(st.floats(0.0, 1.0), max_size=4)):
            add_outside(end + 1 + int(v * (gap - 2)))
        t = end + gap
    for v in draw(st.lists(st.floats(0.0, 1.0), max_size=3)):
        add_outside(START_NS - 1 - int(v * NS_PER_S))
    order = np.random.default_rng(draw(st.integers(0, 2**32 - 1))).permutation(len(times))
    return Scene(
        make_layout(axes, sweeps),
        draw(st.integers(1, 20)),
        np.array(times, dtype=np.int64)[order],
        np.array(points, dtype=np.float64).reshape(-1, 3)[order],
        np.array(valid, dtype=bool)[order],
        np.array(rows, dtype=np.int64)[order],
        np.array(arcs, dtype=np.float64)[order],
    )


@settings(max_examples=100, deadline=None)
@given(scene=scenes())
def test_every_pose_of_a_sweep_falls_in_exactly_one_bin(scene: Scene) -> None:
    placement = place_frames(scene.layout, scene.time_ns, scene.position_mm, scene.valid, scene.cols)
    np.testing.assert_array_equal(placement.row, scene.expected_row)
    off = scene.expected_row < 0
    np.testing.assert_array_equal(placement.col[off], -1)
    assert np.isnan(placement.arc_mm[off]).all()
    np.testing.assert_allclose(placement.arc_mm[~off], scene.expected_arc_mm[~off], atol=1e-6)
    for sweep in scene.layout.sweeps:
        on = placement.row == sweep.row
        col, arc = placement.col[on], placement.arc_mm[on]
        assert np.all((col >= 0) & (col < scene.cols))
        # Bins are equal lengths of the sweep's own path, from 0 to its end: each frame lies within
        # its bin's stretch, and further along the path never means an earlier bin (no overlaps).
        segment = sweep.length_mm / scene.cols
        assert np.all(col * segment - 1e-6 <= arc)
        assert np.all(arc <= (col + 1) * segment + 1e-6)
        by_arc = np.argsort(arc, kind="stable")
        assert np.all(np.diff(col[by_arc]) >= 0)
        inside = np.abs(arc / segment - np.round(arc / segment)) > 1e-6
        np.testing.assert_array_equal(col[inside], np.floor(arc[inside] / segment))


def test_columns_follow_the_position_and_overshoot_lands_in_the_end_bins() -> None:
    axes = Axes.turned(0.0, -1.0)
    sweep = make_sweep(axes, 0, (START_NS, START_NS + 10 * NS_PER_S), (0.0, 150.0), 0.0, reversed_=True)
    along = np.array([-20.0, 0.0, 9.9, 10.1, 75.0, 149.0, 170.0])
    # A reversed sweep: the probe reaches column 0 last; column 0 lies at the high end of x.
    times = START_NS + np.linspace(10, 0, len(along)).astype(np.int64) * NS_PER_S
    points = axes.col0_sign * along[:, None] * axes.scan
    placement = place_frames(make_layout(axes, [sweep]), times, points, np.ones(7, bool), 15)
    assert placement.row.tolist() == [0] * 7
    assert placement.col.tolist() == [0, 0, 0, 1, 7, 14, 14]
    np.testing.assert_allclose(placement.arc_mm, [0.0, 0.0, 9.9, 10.1, 75.0, 149.0, 150.0])


# --- the frames chosen for every bin ----------------------------------------------------------------


AXES = Axes.turned(0.0, 1.0)
SEGMENT_MM = 10.0


def straight_layout(n_sweeps: int = 1, cols: int = 3) -> SweepLayout:
    """Sweeps along x from x = 100 mm, `cols` segments of 10 mm, 20 mm apart, 10 s each."""
    return make_layout(
        AXES,
        [
            make_sweep(
                AXES,
                row,
                (START_NS + 20 * row * NS_PER_S, START_NS + (20 * row + 10) * NS_PER_S),
                (100.0, 100.0 + cols * SEGMENT_MM),
                20.0 * row,
            )
            for row in range(n_sweeps)
        ],
    )


def frames_at(layout: SweepLayout, rows_arcs: list[tuple[int, float]], seed: int = 0) -> FramePlacement:
    """Frames placed at (row, arc length) pairs, in a shuffled order; ground truth via place_frames."""
    order = np.random.default_rng(seed).permutation(len(rows_arcs))
    times, points = [], []
    for i in order:
        row, arc = rows_arcs[i]
        sweep = layout.sweeps[row]
        times.append((sweep.start_ns + sweep.end_ns) // 2)
        points.append(point_on(sweep, np.array([sweep.path_along_mm[0] + arc]))[0])
    n = len(times)
    cols = round(layout.sweeps[0].length_mm / SEGMENT_MM)
    return place_frames(layout, np.array(times, dtype=np.int64), np.array(points), np.ones(n, bool), cols)


def chosen_arcs(placement: FramePlacement, selection: BinSelection, row: int, col: int) -> list[float]:
    return [round(float(a), 6) for a in placement.arc_mm[selection.frame[row, col]]]


FULL_BINS = [(0, 10.5 + k * 1.5) for k in range(6)] + [(0, 20.5 + k * 1.5) for k in range(6)]
"""Six frames in bins (0, 1) and (0, 2) each."""


def test_nearest_takes_the_five_frames_nearest_the_segment_centre_in_path_order() -> None:
    layout = straight_layout()
    bin0 = [0.5, 9.5, 4.8, 1.5, 6.0, 3.0, 5.3, 4.2]
    placement = frames_at(layout, [(0, a) for a in bin0] + FULL_BINS)
    distinct = np.ones(len(placement.row), bool)
    selection = select_bin_frames(layout, placement, distinct, GridConfig(cols=3), "S01")
    assert selection.frame.shape == (1, 3, 5)
    assert chosen_arcs(placement, selection, 0, 0) == [3.0, 4.2, 4.8, 5.3, 6.0]
    np.testing.assert_allclose(selection.distance_mm[0, 0], [2.0, 0.8, 0.2, 0.3, 1.0], atol=1e-9)
    assert chosen_arcs(placement, selection, 0, 1) == [12.0, 13.5, 15.0, 16.5, 18.0]
    assert selection.n_candidates.tolist() == [[8, 6, 6]]
    assert not selection.repeated.any()
    np.testing.assert_allclose(selection.center_mm[0], [[105, 0, 0], [115, 0, 0], [125, 0, 0]], atol=1e-9)

    # A frame that repeats the one before it is no candidate: the next nearest takes its place.
    distinct[np.isclose(placement.arc_mm, 4.8)] = False
    selection = select_bin_frames(layout, placement, distinct, GridConfig(cols=3), "S01")
    assert chosen_arcs(placement, selection, 0, 0) == [1.5, 3.0, 4.2, 5.3, 6.0]
    assert selection.n_candidates[0, 0] == 7


def test_spread_takes_the_frames_nearest_evenly_spaced_points() -> None:
    layout = straight_layout()
    placement = frames_at(layout, [(0, 0.1 + 0.5 * k) for k in range(20)] + FULL_BINS)
    distinct = np.ones(len(placement.row), bool)
    spread = select_bin_frames(layout, placement, distinct, GridConfig(3, sampling=Sampling.SPREAD), "S01")
    nearest = select_bin_frames(layout, placement, distinct, GridConfig(3), "S01")
    assert chosen_arcs(placement, spread, 0, 0) == [1.1, 3.1, 5.1, 7.1, 9.1]
    assert chosen_arcs(placement, nearest, 0, 0) == [4.1, 4.6, 5.1, 5.6, 6.1]


def test_with_strict_bins_bins_short_of_distinct_frames_are_an_error_naming_every_one() -> None:
    layout = straight_layout(n_sweeps=2)
    rows_arcs = (
        [(0, 0.5 + k) for k in range(9)]
        + [(0, 12.0), (0, 15.0), (0, 18.0)]
        + [(0, 21.0 + k) for k in range(5)]
        + [(1, 1.0 + 2 * k) for k in range(4)]
        + [(1, 11.0 + k) for k in range(5)]
        + [(1, 21.0 + k) for k in range(5)]
    )
    placement = frames_at(layout, rows_arcs)
    distinct = np.ones(len(placement.row), bool)
    message = (
        r"^Subject 'S07': 2 bins have fewer than 5 distinct frames \(row,col: count\) \(0,1\): 3, "
        r"\(1,0\): 4\. Sweep slower or pass --allow-repeat to repeat frames \(or leave out --strict-bins: "
        r"by default a short bin takes the nearest frames past its edges\)\.$"
    )
    with pytest.raises(GridError, match=message):
        select_bin_frames(layout, placement, distinct, GridConfig(cols=3, strict_bins=True), "S07")
    # By default both bins take the nearest frames of their sweeps, past their edges.
    selection = select_bin_frames(layout, placement, distinct, GridConfig(cols=3), "S07")
    assert selection.n_outside.tolist() == [[0, 2, 0], [1, 0, 0]]


SHORT_MIDDLE = [(0, 0.5 + k) for k in range(9)] + [(0, 12.0), (0, 13.5), (0, 15.0), (0, 18.0)] + FULL_BINS[6:]
"""Bin (0, 1) holds four frames; its neighbours nine (0.5 .. 8.5 mm) and six (20.5 .. 28 mm)."""


def test_a_short_bin_takes_the_nearest_frames_past_its_edge_and_says_how_far() -> None:
    layout = straight_layout()
    placement = frames_at(layout, SHORT_MIDDLE)
    distinct = np.ones(len(placement.row), bool)
    selection = select_bin_frames(layout, placement, distinct, GridConfig(cols=3), "S01")
    # The fifth frame nearest the centre (15 mm) is 20.5 mm, in bin (0, 2), 0.5 mm past the edge at 20.
    assert chosen_arcs(placement, selection, 0, 1) == [12.0, 13.5, 15.0, 18.0, 20.5]
    np.testing.assert_allclose(selection.distance_mm[0, 1], [3.0, 1.5, 0.0, 3.0, 5.5], atol=1e-9)
    assert selection.n_candidates.tolist() == [[9, 4, 6]]
    assert selection.n_outside.tolist() == [[0, 1, 0]]
    np.testing.assert_allclose(selection.outside_mm, [[0.0, 0.5, 0.0]], atol=1e-9)
    assert not selection.repeated.any()
    # The bins with enough frames keep to their own.
    assert chosen_arcs(placement, selection, 0, 2) == [22.0, 23.5, 25.0, 26.5, 28.0]


def test_strict_bins_refuses_the_short_bin_and_says_what_the_default_does() -> None:
    layout = straight_layout()
    placement = frames_at(layout, SHORT_MIDDLE)
    distinct = np.ones(len(placement.row), bool)
    with pytest.raises(GridError, match=r"\(0,1\): 4\. .*leave out --strict-bins: by default"):
        select_bin_frames(layout, placement, distinct, GridConfig(cols=3, strict_bins=True), "S01")


def test_an_empty_bin_takes_frames_from_both_sides_one_shared_with_a_neighbour() -> None:
    layout = straight_layout()
    placement = frames_at(layout, [(0, 0.25 + k) for k in range(9)] + FULL_BINS[6:])
    distinct = np.ones(len(placement.row), bool)
    selection = select_bin_frames(layout, placement, distinct, GridConfig(cols=3), "S01")
    assert chosen_arcs(placement, selection, 0, 1) == [7.25, 8.25, 20.5, 22.0, 23.5]
    assert selection.n_candidates[0, 1] == 0
    assert selection.n_outside[0, 1] == 5
    np.testing.assert_allclose(selection.outside_mm[0, 1], 3.5, atol=1e-9)  # 23.5 mm, past the edge at 20
    # 7.25 mm is also among the five nearest the centre of its own bin (5 mm): two bins store it.
    assert 7.25 in chosen_arcs(placement, selection, 0, 0)
    assert selection.n_outside[0, 0] == 0


def test_frames_beyond_reach_leave_a_bin_short_unless_repeats_are_allowed() -> None:
    layout = straight_layout()
    # Bin (0, 1) holds 14 and 16 mm; its neighbours' frames lie over half a segment past its edges.
    rows_arcs = [(0, 0.5 + k) for k in range(5)] + [(0, 14.0), (0, 16.0)] + [(0, 25.5 + k) for k in range(5)]
    placement = frames_at(layout, rows_arcs)
    distinct = np.ones(len(placement.row), bool)
    message = (
        r"^Subject 'S01': 1 bins have fewer than 5 distinct frames within 0\.5 segment of their edges "
        r"\(row,col: count\) \(0,1\): 2\. Sweep slower or pass --allow-repeat to repeat frames\.$"
    )
    with pytest.raises(GridError, match=message):
        select_bin_frames(layout, placement, distinct, GridConfig(cols=3), "S01")
    selection = select_bin_frames(layout, placement, distinct, GridConfig(3, allow_repeat=True), "S01")
    assert chosen_arcs(placement, selection, 0, 1) == [14.0, 16.0, 14.0, 16.0, 14.0]
    assert selection.repeated.tolist() == [[False, True, False]]
    assert selection.n_outside.tolist() == [[0, 0, 0]]


def test_a_bin_of_repeats_takes_the_frames_nearest_its_centre_repeats_included_and_is_flagged() -> None:
    layout = straight_layout()
    # Bin (0, 0) holds nine frames that each look like a repeat of the one before (a probe without
    # contact shows the same dark image); 10.5 to 15 mm, in bin (0, 1), are within its reach.
    placement = frames_at(layout, [(0, 0.25 + k) for k in range(9)] + FULL_BINS)
    repeats = placement.arc_mm < 10.0
    with pytest.raises(GridError, match=r"\(0,0\): 4\. Sweep slower"):
        select_bin_frames(layout, placement, ~repeats, GridConfig(cols=3), "S01")
    selection = select_bin_frames(layout, placement, ~repeats, GridConfig(cols=3), "S01", repeats=repeats)
    assert chosen_arcs(placement, selection, 0, 0) == [3.25, 4.25, 5.25, 6.25, 7.25]
    assert selection.repeated.tolist() == [[True, False, False]]
    assert selection.n_outside.tolist() == [[0, 0, 0]]
    assert selection.n_candidates.tolist() == [[0, 6, 6]]
    # A bin with enough distinct frames within reach never takes a repeat.
    some = repeats & (placement.arc_mm > 6.0)
    selection = select_bin_frames(layout, placement, ~some, GridConfig(cols=3), "S01", repeats=some)
    assert chosen_arcs(placement, selection, 0, 0) == [1.25, 2.25, 3.25, 4.25, 5.25]
    assert not selection.repeated.any()
    # With --strict-bins the bin is refused as before.
    with pytest.raises(GridError, match=r"fewer than 5 distinct frames \(row,col: count\) \(0,0\): 0\."):
        select_bin_frames(
            layout, placement, ~repeats, GridConfig(cols=3, strict_bins=True), "S01", repeats=repeats
        )
    # Short even with the repeats: the message counts them.
    few = np.zeros_like(repeats)
    message = r"fewer than 5 frames within 0\.5 segment of their edges, repeats included \(row,col: count\) "
    message += r"\(0,0\): 4\."
    with pytest.raises(GridError, match=message):
        select_bin_frames(layout, placement, ~repeats, GridConfig(cols=3), "S01", repeats=few)


def test_strict_bins_with_allow_repeat_cycles_the_frames_of_a_short_bin_and_flags_it() -> None:
    layout = straight_layout()
    rows_arcs = [(0, 0.5 + k) for k in range(9)] + [(0, 18.0), (0, 12.0), (0, 15.0)] + FULL_BINS[6:]
    placement = frames_at(layout, rows_arcs)
    distinct = np.ones(len(placement.row), bool)
    config = GridConfig(3, allow_repeat=True, strict_bins=True)
    selection = select_bin_frames(layout, placement, distinct, config, "S01")
    assert chosen_arcs(placement, selection, 0, 1) == [12.0, 15.0, 18.0, 12.0, 15.0]
    assert selection.repeated.tolist() == [[False, True, False]]
    assert selection.n_candidates.tolist() == [[9, 3, 6]]
    assert selection.n_outside.tolist() == [[0, 0, 0]]
    np.testing.assert_allclose(selection.distance_mm[0, 1], [3.0, 0.0, 3.0, 3.0, 0.0], atol=1e-9)


@pytest.mark.parametrize("strict", [True, False])
def test_an_empty_bin_beyond_reach_is_an_error_even_when_repeats_are_allowed(strict: bool) -> None:
    layout = straight_layout()
    rows_arcs = [(0, 0.5 + k) for k in range(5)] + [(0, 25.5 + k) for k in range(5)]
    placement = frames_at(layout, rows_arcs)
    distinct = np.ones(len(placement.row), bool)
    config = GridConfig(3, allow_repeat=True, strict_bins=strict)
    with pytest.raises(
        GridError, match=r"'S01': 1 bins have no distinct frame.* \(0,1\): 0\. Sweep slower"
    ) as error:
        select_bin_frames(layout, placement, distinct, config, "S01")
    assert "--allow-repeat" not in str(error.value)  # it is on already
    assert ("--strict-bins" in str(error.value)) == strict


@settings(max_examples=60, deadline=None)
@given(
    arcs=st.lists(st.floats(0.0, 30.0), min_size=1, max_size=40),
    strict=st.booleans(),
)
def test_chosen_frames_lie_within_reach_and_the_flags_count_them(arcs: list[float], strict: bool) -> None:
    layout = straight_layout()
    placement = frames_at(layout, [(0, a) for a in arcs])
    distinct = np.ones(len(placement.row), bool)
    config = GridConfig(3, allow_repeat=True, strict_bins=strict)
    try:
        selection = select_bin_frames(layout, placement, distinct, config, "S01")
    except GridError:
        return  # a bin with no frame within reach
    for c in range(3):
        chosen = selection.frame[0, c]
        arc, col = placement.arc_mm[chosen], placement.col[chosen]
        outside = col != c
        past = np.maximum(np.maximum(c * SEGMENT_MM - arc, arc - (c + 1) * SEGMENT_MM), 0.0)
        assert np.all(past <= REACH_SEGMENTS * SEGMENT_MM + 1e-9)
        assert selection.n_outside[0, c] == np.count_nonzero(outside)
        np.testing.assert_allclose(selection.outside_mm[0, c], past[outside].max(initial=0.0), atol=1e-9)
        assert selection.repeated[0, c] == (len(set(chosen.tolist())) < 5)
        if strict or selection.n_candidates[0, c] >= 5:
            assert not outside.any()


@settings(max_examples=80, deadline=None)
@given(
    arcs=st.lists(
        st.floats(0.0, 29.99).filter(lambda a: abs(a / 5.0 - round(a / 5.0)) > 1e-6), min_size=1, max_size=40
    )
)
def test_each_bins_order_begins_with_the_frames_it_takes(arcs: list[float]) -> None:
    # The decode keeps the front of each bin's order (keep_frames); with every frame distinct, the
    # front k of it are the k the bin takes, its own frames or, short of them, the nearest within reach.
    layout = straight_layout()
    placement = frames_at(layout, [(0, a) for a in arcs])
    n = len(arcs)
    order = bin_order(layout, placement, np.ones(n, bool), 3)
    config = GridConfig(3, allow_repeat=True)
    try:
        selection = select_bin_frames(layout, placement, np.ones(n, bool), config, "S01")
    except GridError:
        return  # a bin with no frame within reach
    for c in range(3):
        in_bin = order.bin == c
        assert order.rank[in_bin].tolist() == list(range(np.count_nonzero(in_bin)))
        assert set(order.frame[in_bin][:5].tolist()) == set(selection.frame[0, c].tolist())


def test_defaults_are_the_authors_grid() -> None:
    config = GridConfig()
    assert (config.cols, config.frames_per_bin, config.sampling, config.allow_repeat, config.strict_bins) == (
        15,
        5,
        Sampling.NEAREST,
        False,
        False,
    )
    assert [s.value for s in Sampling] == ["nearest", "spread"]


@pytest.mark.parametrize("strict", [True, False])
def test_the_ingest_option_reaches_the_grid(strict: bool) -> None:
    settings_ = resolve(IngestConfig(strict_bins=strict), SessionSettings())
    assert settings_.grid_config().strict_bins is strict
    assert IngestConfig(strict_bins=strict).parameters()["strict_bins"] is strict
