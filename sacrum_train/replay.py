"""Proportional prioritized replay of transitions stored as references to frames, never as pixels.

A transition names its subject, the bins of its frame history, which of each bin's frames was shown and the
actions; the observation is rebuilt from the frame store when a batch is sampled. That keeps a 50,000-item
buffer near 2 MB, where a buffer of two 64x64 uint8 images per item takes 410 MB.

Sampling follows Schaul et al. (2016), "Prioritized Experience Replay", proportional variant:
P(i) = p_i^alpha / sum_k p_k^alpha with p_i = |delta_i| + eps, stratified over B equal segments of the total,
and importance weights w_i = (N P(i))^-beta divided by the largest weight in the batch.

Invariants:
    * The sum tree holds p^alpha: the exponent is applied exactly once, when a priority is written.
    * New items get max_priority^alpha, where max_priority is the largest raw priority written so far
      (1.0 before any update); it never decreases.
    * Leaves at and beyond ``len(replay)`` are zero, so they are never sampled.
    * alpha = 0 makes every stored priority 1: sampling is uniform and every weight is 1.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, NamedTuple, TypeAlias, overload

import numpy as np
import numpy.typing as npt

from sacrum_train.errors import CheckpointError, TrainConfigError

__all__ = ["PrioritizedReplay", "ReplayState", "SumTree", "Transition"]

ReplayState: TypeAlias = dict[str, npt.NDArray[Any] | int]
"""What `PrioritizedReplay.state_dict` returns: numpy arrays and Python ints only."""


class SumTree:
    """A binary sum tree over `capacity` float64 leaves, updated and searched a whole batch at a time.

    The tree is one array of 2 * L nodes, L the next power of two >= capacity: node 1 is the root, node n has
    children 2n and 2n + 1, and leaf i is node L + i. Leaves from capacity to L stay zero.

    Args:
        capacity: Number of leaves.
    """

    def __init__(self, capacity: int) -> None:
        if capacity < 1:
            raise TrainConfigError(f"A sum tree needs at least one leaf; got capacity={capacity}.")
        self._capacity = capacity
        self._depth = max(1, (capacity - 1).bit_length())
        self._first_leaf = 1 << self._depth
        self._nodes = np.zeros(2 * self._first_leaf, dtype=np.float64)

    @property
    def capacity(self) -> int:
        """Number of leaves."""
        return self._capacity

    @property
    def total(self) -> float:
        """Sum of all leaves."""
        return float(self._nodes[1])

    @property
    def nodes(self) -> npt.NDArray[np.float64]:
        """The node array itself, shape [2 * L] (read-only view; for checkpoints and nbytes)."""
        view = self._nodes.view()
        view.flags.writeable = False
        return view

    @overload
    def __getitem__(self, index: int) -> float: ...
    @overload
    def __getitem__(self, index: npt.NDArray[np.int64]) -> npt.NDArray[np.float64]: ...
    def __getitem__(self, index: int | npt.NDArray[np.int64]) -> float | npt.NDArray[np.float64]:
        """Leaf values: a float for an int, an array of the index array's shape for an array."""
        if isinstance(index, int | np.integer):
            if not 0 <= index < self._capacity:
                raise IndexError(f"Leaf {index} out of range for a sum tree of {self._capacity} leaves.")
            return float(self._nodes[self._first_leaf + index])
        leaves = self._check_indices(np.asarray(index))
        return self._nodes[self._first_leaf + leaves]

    def update(self, indices: npt.NDArray[np.int64], priorities: npt.NDArray[np.float64]) -> None:
        """Set leaves to new values and recompute their ancestors, one tree level per numpy operation.

        Args:
            indices: Leaf ids, shape [B]; when an id repeats, the last of its values is kept.
            priorities: New leaf values, shape [B], finite and >= 0.
        """
        leaves = self._check_indices(np.asarray(indices).reshape(-1))
        values = np.asarray(priorities, dtype=np.float64).reshape(-1)
        if values.shape != leaves.shape:
            raise ValueError(f"update got {leaves.size} indices but {values.size} priorities.")
        bad = ~(np.isfinite(values) & (values >= 0))
        if bad.any():
            raise ValueError(f"Priorities must be finite and >= 0; got {values[bad][:5]}.")
        # The first occurrence in the reversed array is the last write of each leaf.
        unique, first_in_reversed = np.unique(leaves[::-1], return_index=True)
        nodes = unique + self._first_leaf
        self._nodes[nodes] = values[::-1][first_in_reversed]
        for _ in range(self._depth):
            nodes = np.unique(nodes >> 1)
            # Recomputed from the children rather than adjusted by deltas, so round-off does not accumulate.
            self._nodes[nodes] = self._nodes[2 * nodes] + self._nodes[2 * nodes + 1]

    def find(self, prefix_sums: npt.NDArray[np.float64]) -> npt.NDArray[np.int64]:
        """The leaf whose cumulative range [c_{i-1}, c_i) contains each value.

        Values are clipped to [0, total]. The descent only enters nodes with a positive sum, so with
        round-off (a value at or just past the total, or past a left sum that lost a bit) the result is still
        a leaf with positive value, inside [0, capacity).

        Args:
            prefix_sums: Values in [0, total], any shape.

        Returns:
            Leaf ids, int64, same shape as prefix_sums.

        Raises:
            ValueError: The total is not positive, so no leaf can be found.
        """
        total = self._nodes[1]
        if not total > 0:
            raise ValueError(
                f"Cannot search a sum tree whose total is {total}; write positive priorities first."
            )
        values = np.clip(np.asarray(prefix_sums, dtype=np.float64), 0.0, total).reshape(-1)
        nodes = np.ones(values.shape, dtype=np.int64)
        for _ in range(self._depth):
            left = 2 * nodes
            left_sum = self._nodes[left]
            go_right = ((values >= left_sum) & (self._nodes[left + 1] > 0)) | (left_sum <= 0)
            values = np.where(go_right, values - left_sum, values)
            nodes = left + go_right
        return (nodes - self._first_leaf).reshape(np.shape(prefix_sums))

    def load_nodes(self, nodes: npt.NDArray[np.float64]) -> None:
        """Replace the whole node array (from `nodes` of a tree of the same capacity)."""
        array = np.asarray(nodes, dtype=np.float64)
        if array.shape != self._nodes.shape:
            raise CheckpointError(
                f"A sum tree of {self._capacity} leaves has {self._nodes.size} nodes; got {array.shape}."
            )
        self._nodes[:] = array

    def _check_indices(self, indices: npt.NDArray[Any]) -> npt.NDArray[np.int64]:
        if indices.size and not np.issubdtype(indices.dtype, np.integer):
            raise TypeError(f"Leaf indices must be integers; got dtype {indices.dtype}.")
        leaves = indices.astype(np.int64, copy=False)
        if leaves.size and (leaves.min() < 0 or leaves.max() >= self._capacity):
            raise IndexError(
                f"Leaf indices must lie in [0, {self._capacity}); got [{leaves.min()}, {leaves.max()}]."
            )
        return leaves


class Transition(NamedTuple):
    """A batch of B transitions as references into the frame store (F frames of history, M actions).

    Attributes:
        subject: int16 [B], the subject's index in the frame store.
        bins: int16 [B, F+1], bin ids (row * cols + col), newest first: column 0 is the bin after the action,
            columns 1.. the observation's frame history (its current bin first).
        slots: uint8 [B, F+1], which of the bin's frames was shown, in the order of `bins`.
        actions: int8 [B, M+1], column 0 the action taken, columns 1.. the observation's action history
            (most recent first); -1 where there is none yet.
        reward: float32 [B].
        terminated: bool [B], True only on a real terminal; a time-limit truncation is not terminal.
    """

    subject: npt.NDArray[np.int16]
    bins: npt.NDArray[np.int16]
    slots: npt.NDArray[np.uint8]
    actions: npt.NDArray[np.int8]
    reward: npt.NDArray[np.float32]
    terminated: npt.NDArray[np.bool_]


_FIELD_DTYPES: dict[str, type[np.generic]] = {
    "subject": np.int16,
    "bins": np.int16,
    "slots": np.uint8,
    "actions": np.int8,
    "reward": np.float32,
    "terminated": np.bool_,
}


class PrioritizedReplay:
    """A ring buffer of transition references with proportional prioritized sampling.

    Args:
        capacity: Number of transitions kept; the oldest is overwritten first.
        frame_history: F, frames in an observation (>= 1).
        action_memory: M, previous actions in an observation (>= 0).
        alpha: Priority exponent; 0 gives uniform sampling.
        eps: Added to |td error| so that no stored item gets priority 0.
    """

    def __init__(
        self, capacity: int, frame_history: int, action_memory: int, alpha: float = 0.6, eps: float = 1e-6
    ) -> None:
        problems = []
        if capacity < 1:
            problems.append(f"capacity must be >= 1 (got {capacity})")
        if frame_history < 1:
            problems.append(f"frame_history must be >= 1 (got {frame_history})")
        if action_memory < 0:
            problems.append(f"action_memory must be >= 0 (got {action_memory})")
        if not alpha >= 0:
            problems.append(f"alpha must be >= 0 (got {alpha})")
        if not eps >= 0:
            problems.append(f"eps must be >= 0 (got {eps})")
        if problems:
            raise TrainConfigError("Invalid prioritized replay: " + "; ".join(problems) + ".")
        self._capacity = capacity
        self.frame_history = frame_history
        self.action_memory = action_memory
        self.alpha = float(alpha)
        self.eps = float(eps)
        widths = {"bins": frame_history + 1, "slots": frame_history + 1, "actions": action_memory + 1}
        self._store: dict[str, npt.NDArray[Any]] = {
            name: np.zeros((capacity, widths[name]) if name in widths else (capacity,), dtype=dtype)
            for name, dtype in _FIELD_DTYPES.items()
        }
        self._tree = SumTree(capacity)
        self._position = 0
        self._size = 0
        self._max_priority = 1.0

    @property
    def capacity(self) -> int:
        """Number of transitions the buffer holds when full."""
        return self._capacity

    @property
    def max_priority(self) -> float:
        """Largest raw priority |td| + eps written so far (1.0 before any update)."""
        return self._max_priority

    @property
    def nbytes(self) -> int:
        """Bytes of all arrays the buffer owns, the sum tree included."""
        return sum(array.nbytes for array in self._store.values()) + self._tree.nodes.nbytes

    def __len__(self) -> int:
        return self._size

    def add(self, batch: Transition) -> None:
        """Append a batch of transitions, each at the current maximum priority.

        Args:
            batch: B transitions; if B exceeds the capacity only the last `capacity` are kept.
        """
        count = self._check_batch(batch)
        skipped = max(0, count - self._capacity)
        self._position = (self._position + skipped) % self._capacity
        kept = count - skipped
        slots = (self._position + np.arange(kept)) % self._capacity
        for name in Transition._fields:
            array: npt.NDArray[Any] = getattr(batch, name)
            self._store[name][slots] = array[skipped:]
        self._tree.update(slots, np.full(kept, self._max_priority**self.alpha))
        self._position = (self._position + kept) % self._capacity
        self._size = min(self._size + kept, self._capacity)

    def sample(
        self, batch_size: int, beta: float, rng: np.random.Generator
    ) -> tuple[Transition, npt.NDArray[np.int64], npt.NDArray[np.float32]]:
        """Draw a stratified batch: one uniform draw in each of `batch_size` equal segments of the total.

        Args:
            batch_size: B, number of transitions drawn (with replacement).
            beta: Importance-sampling exponent, 0 (no correction) to 1 (full correction).
            rng: Source of the draws.

        Returns:
            The transitions (copies), their buffer indices int64 [B] and importance weights float32 [B]
            w_i = (N P(i))^-beta / max_j w_j.
        """
        if self._size == 0:
            raise ValueError("Cannot sample from an empty replay buffer; add transitions first.")
        if batch_size < 1:
            raise ValueError(f"batch_size must be >= 1; got {batch_size}.")
        total = self._tree.total
        segment = total / batch_size
        indices = self._tree.find((np.arange(batch_size) + rng.random(batch_size)) * segment)
        probabilities = self._tree[indices] / total
        weights = (self._size * probabilities) ** -beta
        weights /= weights.max()
        batch = Transition(*(self._store[name][indices] for name in Transition._fields))
        return batch, indices, weights.astype(np.float32)

    def update_priorities(
        self, indices: npt.NDArray[np.int64], td_errors: npt.NDArray[np.floating[Any]]
    ) -> None:
        """Set the priorities of sampled transitions to (|td error| + eps)^alpha.

        Args:
            indices: Buffer indices from `sample`, shape [B]; for a repeated index the last error is kept.
            td_errors: TD errors, shape [B], finite.
        """
        index_array = np.asarray(indices).reshape(-1)
        if index_array.size and (index_array.min() < 0 or index_array.max() >= self._size):
            raise IndexError(f"Replay indices must lie in [0, {self._size}); got {index_array}.")
        raw = np.abs(np.asarray(td_errors, dtype=np.float64).reshape(-1)) + self.eps
        if not np.all(np.isfinite(raw)):
            raise ValueError(f"TD errors must be finite; got {td_errors}.")
        self._tree.update(index_array, raw**self.alpha)
        if raw.size:
            self._max_priority = max(self._max_priority, float(raw.max()))

    def state_dict(self) -> ReplayState:
        """Everything needed to resume, as copies: numpy arrays and Python ints only."""
        state: ReplayState = {name: array.copy() for name, array in self._store.items()}
        state["tree"] = self._tree.nodes.copy()
        state["max_priority"] = np.array(self._max_priority, dtype=np.float64)
        state["alpha"] = np.array(self.alpha, dtype=np.float64)
        state["eps"] = np.array(self.eps, dtype=np.float64)
        state.update(
            capacity=self._capacity,
            frame_history=self.frame_history,
            action_memory=self.action_memory,
            position=self._position,
            size=self._size,
        )
        return state

    def load_state_dict(self, state: Mapping[str, npt.ArrayLike]) -> None:
        """Restore a buffer saved by `state_dict` (arrays may also be CPU tensors) into this one.

        Raises:
            CheckpointError: A key is missing, or the saved buffer's shape or exponents differ from this one.
        """
        missing = [
            key for key in (*_FIELD_DTYPES, "tree", "max_priority", "position", "size") if key not in state
        ]
        if missing:
            raise CheckpointError(
                f"Replay state lacks {missing}; was it written by PrioritizedReplay.state_dict?"
            )
        problems = []
        for key, mine in (
            ("capacity", self._capacity),
            ("frame_history", self.frame_history),
            ("action_memory", self.action_memory),
            ("alpha", self.alpha),
            ("eps", self.eps),
        ):
            if key in state and float(np.asarray(state[key])) != mine:
                problems.append(f"{key} {float(np.asarray(state[key])):g} (this buffer: {mine:g})")
        arrays = {name: np.asarray(state[name]) for name in self._store}
        for name, array in arrays.items():
            if array.shape != self._store[name].shape:
                problems.append(f"{name} of shape {array.shape} (this buffer: {self._store[name].shape})")
        if problems:
            raise CheckpointError(
                "Replay state does not fit this buffer: "
                + "; ".join(problems)
                + ". Build the buffer with the "
                "saved run's settings."
            )
        for name, array in arrays.items():
            self._store[name][:] = array
        self._tree.load_nodes(np.asarray(state["tree"], dtype=np.float64))
        self._max_priority = float(np.asarray(state["max_priority"]))
        self._position = int(np.asarray(state["position"]))
        self._size = int(np.asarray(state["size"]))

    def _check_batch(self, batch: Transition) -> int:
        count = len(batch.subject)
        widths = {
            "bins": self.frame_history + 1,
            "slots": self.frame_history + 1,
            "actions": self.action_memory + 1,
        }
        problems = []
        for name in Transition._fields:
            array = getattr(batch, name)
            expected = (count, widths[name]) if name in widths else (count,)
            if np.shape(array) != expected:
                problems.append(f"{name} has shape {np.shape(array)}, expected {expected}")
            if np.asarray(array).dtype != _FIELD_DTYPES[name]:
                problems.append(
                    f"{name} has dtype {np.asarray(array).dtype}, expected {np.dtype(_FIELD_DTYPES[name])}"
                )
        if problems:
            raise ValueError("Transition batch does not fit the replay buffer: " + "; ".join(problems) + ".")
        return count
