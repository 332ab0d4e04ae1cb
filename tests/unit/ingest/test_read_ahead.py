"""An iterator drawn in a thread ahead of its consumer: the same items in order, errors where they arose,
and nothing left running when the consumer stops early."""

from __future__ import annotations

import threading
from collections.abc import Iterator

import pytest

from sacrum_data.ingest.read_ahead import read_ahead


class Items:
    """A generator of 0..n-1 that records how far it got, whether it was closed and on which thread."""

    def __init__(self, n: int, fail_at: int | None = None) -> None:
        self.n, self.fail_at = n, fail_at
        self.produced = 0
        self.closed = False
        self.threads: set[str] = set()

    def __iter__(self) -> Iterator[int]:
        try:
            for i in range(self.n):
                self.threads.add(threading.current_thread().name)
                if i == self.fail_at:
                    raise OSError(f"item {i} is unreadable")
                self.produced += 1
                yield i
        finally:
            self.closed = True


def read_ahead_threads() -> list[threading.Thread]:
    return [t for t in threading.enumerate() if t.name == "read-ahead"]


def test_every_item_arrives_in_order_drawn_in_another_thread() -> None:
    items = Items(100)
    with read_ahead(iter(items), depth=3) as drawn:
        assert list(drawn) == list(range(100))
    assert items.threads == {"read-ahead"}
    assert items.closed
    assert not read_ahead_threads()


def test_the_next_item_is_drawn_while_the_consumer_works_on_one() -> None:
    second_drawn = threading.Event()

    def items() -> Iterator[int]:
        yield 0
        second_drawn.set()
        yield 1

    with read_ahead(items()) as drawn:
        assert next(drawn) == 0
        # Drawn in this thread, the generator could not go on until asked: the wait would time out.
        assert second_drawn.wait(timeout=10)
        assert list(drawn) == [1]


def test_the_thread_runs_at_most_depth_items_ahead() -> None:
    items = Items(50)
    with read_ahead(iter(items), depth=4) as drawn:
        for consumed, _ in enumerate(drawn, start=1):
            # the queue's 4, and one the producer holds while it waits for room
            assert items.produced - consumed <= 4 + 1


def test_an_error_of_the_items_is_raised_where_its_item_would_have_been() -> None:
    items = Items(10, fail_at=6)
    got: list[int] = []
    with pytest.raises(OSError, match="item 6 is unreadable"), read_ahead(iter(items)) as drawn:
        got.extend(drawn)
    assert got == [0, 1, 2, 3, 4, 5]
    assert items.closed
    assert not read_ahead_threads()


@pytest.mark.parametrize("how", ["break", "error"])
def test_a_consumer_that_stops_early_stops_the_thread_and_closes_the_items(how: str) -> None:
    items = Items(10_000)
    try:
        with read_ahead(iter(items), depth=2) as drawn:
            for i in drawn:
                if i == 3:
                    if how == "error":
                        raise KeyError("the consumer's own error")
                    break
    except KeyError:
        assert how == "error"
    assert items.closed
    assert items.produced < 10
    assert not read_ahead_threads()


def test_depth_must_be_positive() -> None:
    with pytest.raises(ValueError, match="depth"), read_ahead(iter([1]), depth=0):
        pass
