"""The sum tree and the prioritized replay of transition references: sums, search, sampling law, resume."""

from __future__ import annotations

import io
from typing import Any

import numpy as np
import numpy.typing as npt
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from sacrum_train.errors import CheckpointError
from sacrum_train.replay import PrioritizedReplay, SumTree, Transition


def _transitions(rng: np.random.Generator, count: int, frames: int = 3, memory: int = 5) -> Transition:
    return Transition(
        subject=rng.integers(0, 25, count).astype(np.int16),
        bins=rng.integers(0, 165, (count, frames + 1)).astype(np.int16),
        slots=rng.integers(0, 5, (count, frames + 1)).astype(np.uint8),
        actions=rng.integers(-1, 5, (count, memory + 1)).astype(np.int8),
        reward=rng.normal(size=count).astype(np.float32),
        terminated=rng.random(count) < 0.1,
    )


def _numbered(start: int, count: int) -> Transition:
    """Transitions whose subject field numbers them, to see which ones the buffer holds."""
    batch = _transitions(np.random.default_rng(start), count)
    return batch._replace(subject=np.arange(start, start + count, dtype=np.int16))


def _chi_square_p(counts: npt.NDArray[np.int64], expected_share: npt.NDArray[np.float64]) -> float:
    expected = expected_share / expected_share.sum() * counts.sum()
    return float(stats.chisquare(counts, expected).pvalue)


@settings(max_examples=60, deadline=None)
@given(
    capacity=st.integers(1, 200),
    updates=st.lists(
        st.lists(
            st.tuples(st.integers(0, 10_000), st.floats(0, 1e3, allow_nan=False)), min_size=1, max_size=40
        ),
        min_size=1,
        max_size=6,
    ),
)
def test_tree_total_is_the_sum_of_its_leaves_after_batched_updates(
    capacity: int, updates: list[list[tuple[int, float]]]
) -> None:
    tree = SumTree(capacity)
    naive = np.zeros(capacity)
    for batch in updates:
        indices = np.array([i % capacity for i, _ in batch], dtype=np.int64)
        values = np.array([v for _, v in batch])
        tree.update(indices, values)
        for index, value in zip(indices, values, strict=True):
            naive[index] = value
        np.testing.assert_array_equal(tree[np.arange(capacity, dtype=np.int64)], naive)
        assert tree.total == pytest.approx(naive.sum(), rel=1e-12, abs=1e-12)


def test_tree_keeps_the_last_value_of_a_repeated_index() -> None:
    tree = SumTree(10)
    tree.update(np.array([3, 7, 3, 3], dtype=np.int64), np.array([1.0, 2.0, 4.0, 5.0]))
    assert tree[3] == 5.0
    assert tree[7] == 2.0
    assert tree.total == 7.0


def test_tree_find_matches_a_cumulative_sum_search() -> None:
    rng = np.random.default_rng(0)
    priorities = rng.exponential(size=1000) * (rng.random(1000) < 0.7)
    tree = SumTree(1000)
    tree.update(np.arange(1000, dtype=np.int64), priorities)
    values = rng.random(20_000) * tree.total
    edges = np.cumsum(priorities)
    after = np.searchsorted(edges, values)
    gap = np.minimum(np.abs(values - edges[np.maximum(after - 1, 0)]), np.abs(edges[after] - values))
    clear = gap > 1e-9 * edges[-1]
    found = tree.find(values)
    np.testing.assert_array_equal(found[clear], np.searchsorted(edges, values[clear], side="right"))
    assert clear.mean() > 0.99
    assert np.all(priorities[found] > 0)


@settings(max_examples=80, deadline=None)
@given(
    priorities=st.lists(
        st.one_of(st.just(0.0), st.floats(1e-12, 1e6, allow_nan=False)), min_size=1, max_size=70
    ).filter(lambda p: sum(p) > 0),
)
def test_tree_find_never_returns_an_empty_or_missing_leaf(priorities: list[float]) -> None:
    tree = SumTree(len(priorities))
    tree.update(np.arange(len(priorities), dtype=np.int64), np.array(priorities))
    edges = np.cumsum(priorities)
    total = tree.total
    values = np.concatenate(
        [[-1.0, 0.0, total, np.nextafter(total, np.inf), 2 * total], edges, edges * (1 - 1e-16)]
    )
    found = tree.find(values)
    assert found.dtype == np.int64
    assert np.all((found >= 0) & (found < len(priorities)))
    assert np.all(np.array(priorities)[found] > 0)


def test_tree_refuses_a_search_without_mass_and_bad_updates() -> None:
    tree = SumTree(4)
    with pytest.raises(ValueError, match="total is 0"):
        tree.find(np.array([0.0]))
    with pytest.raises(IndexError, match=r"\[0, 4\)"):
        tree.update(np.array([4], dtype=np.int64), np.array([1.0]))
    with pytest.raises(ValueError, match="finite and >= 0"):
        tree.update(np.array([0], dtype=np.int64), np.array([np.nan]))


def test_sampling_frequency_is_proportional_to_priority_with_alpha_one() -> None:
    replay = PrioritizedReplay(8, frame_history=1, action_memory=0, alpha=1.0)
    replay.add(_transitions(np.random.default_rng(0), 8, frames=1, memory=0))
    td = np.arange(1.0, 9.0)
    replay.update_priorities(np.arange(8, dtype=np.int64), td)
    rng = np.random.default_rng(1)
    counts = np.zeros(8, dtype=np.int64)
    for _ in range(400):
        _, indices, _ = replay.sample(50, 0.4, rng)
        counts += np.bincount(indices, minlength=8)
    # Stratified draws vary less than multinomial ones, so the multinomial chi-square test is conservative.
    assert _chi_square_p(counts, td + replay.eps) > 1e-3
    assert _chi_square_p(counts, np.ones(8)) < 1e-9


def test_alpha_zero_samples_uniformly_with_unit_weights() -> None:
    replay = PrioritizedReplay(10, frame_history=2, action_memory=1, alpha=0.0)
    replay.add(_transitions(np.random.default_rng(0), 10, frames=2, memory=1))
    replay.update_priorities(np.arange(10, dtype=np.int64), 10.0 ** np.arange(10))
    rng = np.random.default_rng(2)
    counts = np.zeros(10, dtype=np.int64)
    for _ in range(400):
        _, indices, weights = replay.sample(37, 1.0, rng)
        counts += np.bincount(indices, minlength=10)
        np.testing.assert_array_equal(weights, 1.0)
    assert _chi_square_p(counts, np.ones(10)) > 1e-3


def test_importance_weights_follow_the_formula() -> None:
    alpha, beta, eps = 0.6, 0.4, 1e-6
    replay = PrioritizedReplay(100, frame_history=3, action_memory=5, alpha=alpha, eps=eps)
    replay.add(_transitions(np.random.default_rng(0), 30))
    td = np.random.default_rng(3).normal(size=30)
    replay.update_priorities(np.arange(30, dtype=np.int64), td)
    _, indices, weights = replay.sample(16, beta, np.random.default_rng(4))
    p = (np.abs(td) + eps) ** alpha
    probability = p / p.sum()
    expected = (30 * probability[indices]) ** -beta
    assert weights.dtype == np.float32
    np.testing.assert_allclose(weights, expected / expected.max(), rtol=1e-6)


def test_new_items_get_the_largest_priority_seen() -> None:
    replay = PrioritizedReplay(10, frame_history=1, action_memory=0, alpha=0.5)
    replay.add(_transitions(np.random.default_rng(0), 2, frames=1, memory=0))
    tree_before = replay.state_dict()["tree"]
    assert isinstance(tree_before, np.ndarray)
    assert tree_before[1] == pytest.approx(2.0)
    replay.update_priorities(np.array([0, 1], dtype=np.int64), np.array([3.0, -8.0]))
    assert replay.max_priority == pytest.approx(8.0 + 1e-6)
    replay.add(_transitions(np.random.default_rng(1), 1, frames=1, memory=0))
    state = replay.state_dict()
    tree = state["tree"]
    assert isinstance(tree, np.ndarray)
    leaves = tree[tree.size // 2 :][:3]
    np.testing.assert_allclose(leaves, (np.array([3.0, 8.0, 8.0]) + 1e-6) ** 0.5)


def test_ring_buffer_overwrites_the_oldest() -> None:
    replay = PrioritizedReplay(5, frame_history=3, action_memory=5, alpha=0.0)
    replay.add(_numbered(0, 3))
    replay.add(_numbered(3, 4))
    assert len(replay) == 5
    assert replay.capacity == 5
    subjects = replay.state_dict()["subject"]
    assert isinstance(subjects, np.ndarray)
    assert sorted(subjects.tolist()) == [2, 3, 4, 5, 6]
    batch, indices, _ = replay.sample(200, 0.4, np.random.default_rng(0))
    assert set(batch.subject.tolist()) == {2, 3, 4, 5, 6}
    np.testing.assert_array_equal(subjects[indices], batch.subject)

    replay.add(_numbered(100, 12))
    subjects = replay.state_dict()["subject"]
    assert isinstance(subjects, np.ndarray)
    assert sorted(subjects.tolist()) == list(range(107, 112))


def test_sample_returns_the_stored_fields_and_dtypes() -> None:
    replay = PrioritizedReplay(50, frame_history=3, action_memory=5)
    added = _transitions(np.random.default_rng(5), 50)
    replay.add(added)
    batch, indices, weights = replay.sample(8, 0.4, np.random.default_rng(6))
    for name in Transition._fields:
        sampled: npt.NDArray[Any] = getattr(batch, name)
        source: npt.NDArray[Any] = getattr(added, name)
        np.testing.assert_array_equal(sampled, source[indices], err_msg=name)
        assert sampled.dtype == source.dtype
    assert indices.dtype == np.int64
    assert weights.shape == (8,)


def test_add_names_every_wrong_field() -> None:
    replay = PrioritizedReplay(10, frame_history=3, action_memory=5)
    batch = _transitions(np.random.default_rng(0), 4)
    bad = batch._replace(bins=batch.bins[:, :2], reward=batch.reward.astype(np.float64))
    with pytest.raises(
        ValueError, match=r"bins has shape \(4, 2\), expected \(4, 4\).*reward has dtype float64"
    ):
        replay.add(bad)
    with pytest.raises(ValueError, match="empty replay buffer"):
        replay.sample(4, 0.4, np.random.default_rng(0))


def _filled_replay() -> PrioritizedReplay:
    replay = PrioritizedReplay(64, frame_history=3, action_memory=5)
    rng = np.random.default_rng(7)
    replay.add(_transitions(rng, 40))
    _, indices, _ = replay.sample(16, 0.4, rng)
    replay.update_priorities(indices, rng.normal(size=16))
    return replay


def test_state_dict_round_trip_through_torch_weights_only_gives_identical_samples() -> None:
    replay = _filled_replay()
    state = replay.state_dict()
    tensors = {
        key: torch.from_numpy(value) if isinstance(value, np.ndarray) else value
        for key, value in state.items()
    }
    buffer = io.BytesIO()
    torch.save(tensors, buffer)
    buffer.seek(0)
    loaded = torch.load(buffer, weights_only=True)

    restored = PrioritizedReplay(64, frame_history=3, action_memory=5)
    restored.load_state_dict(loaded)
    assert len(restored) == len(replay)
    assert restored.max_priority == replay.max_priority
    for original in (replay, restored):
        original.add(_transitions(np.random.default_rng(8), 30))
    first = replay.sample(32, 0.7, np.random.default_rng(9))
    second = restored.sample(32, 0.7, np.random.default_rng(9))
    for a, b in zip(first[0], second[0], strict=True):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(first[1], second[1])
    np.testing.assert_array_equal(first[2], second[2])


def test_state_dict_is_a_copy_and_refuses_another_shape() -> None:
    replay = _filled_replay()
    state = replay.state_dict()
    replay.add(_transitions(np.random.default_rng(1), 64))
    assert state["size"] == 40
    other = PrioritizedReplay(64, frame_history=2, action_memory=5, alpha=0.5)
    with pytest.raises(
        CheckpointError, match=r"frame_history 3 \(this buffer: 2\); alpha 0.6 .*bins of shape"
    ):
        other.load_state_dict(state)
    with pytest.raises(CheckpointError, match=r"lacks \['tree'\]"):
        other.load_state_dict({key: value for key, value in state.items() if key != "tree"})


def test_references_take_under_one_percent_of_a_pixel_buffer() -> None:
    replay = PrioritizedReplay(50_000, frame_history=3, action_memory=5)
    pixel_buffer = 50_000 * 2 * 64 * 64
    assert replay.nbytes < 0.01 * pixel_buffer
