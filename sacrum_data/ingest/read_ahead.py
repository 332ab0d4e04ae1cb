"""An iterator drawn in a thread, a few items ahead of its consumer: the video decode beside the frames' work.

A video's decode (FFmpeg's threads, and PyAV handing each frame over) and the work on each frame
(resize, phase correlation, motion: OpenCV) both run in C with the GIL released, but one after the other
when a single thread drives both: the decoder waits while a frame is resized, the resize while the
next frame is decoded. Drawn in a thread, the decode goes on while the consumer works (docs/decisions.md,
"Ingest speed"). Items arrive in order, so what the consumer computes is the same.

Only for iterators that spend their time in C: a thread running Python beside the consumer takes the
GIL from it for a switch interval at a time, which slows both.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Generic, TypeVar

__all__ = ["read_ahead"]

T = TypeVar("T")

_POLL_S = 0.05
"""How often a producer blocked on a full queue looks whether its consumer has stopped."""


class _Failed:
    """The producer's exception, handed over in place of the next item."""

    def __init__(self, error: BaseException) -> None:
        self.error = error


_END = object()


class _Producer(Generic[T]):
    """Draws `items` into `queue` until they end, fail, or `stopped` is set."""

    def __init__(self, items: Iterator[T], depth: int) -> None:
        self.items = items
        self.queue: queue.Queue[object] = queue.Queue(maxsize=depth)
        self.stopped = threading.Event()

    def run(self) -> None:
        try:
            for item in self.items:
                if not self._put(item):
                    return
            self._put(_END)
        except BaseException as error:  # re-raised in the consumer's thread
            self._put(_Failed(error))
        finally:
            close = getattr(self.items, "close", None)
            if close is not None:
                close()  # a generator's cleanup (its file closed) runs here, not at garbage collection

    def _put(self, item: object) -> bool:
        """Hand `item` over; False when the consumer stopped first."""
        while not self.stopped.is_set():
            try:
                self.queue.put(item, timeout=_POLL_S)
            except queue.Full:
                continue
            return True
        return False

    def drawn(self) -> Iterator[T]:
        while True:
            item = self.queue.get()
            if item is _END:
                return
            if isinstance(item, _Failed):
                raise item.error
            yield item  # type: ignore[misc]


@contextmanager
def read_ahead(items: Iterator[T], depth: int = 8) -> Iterator[Iterator[T]]:
    """`items`, drawn in a thread up to `depth` ahead of the caller, as an iterator used within.

    An exception of `items` is raised where the caller draws the item it replaced. Leaving the block
    early (a break, the caller's exception) stops the thread and closes `items` before going on.
    """
    if depth < 1:
        raise ValueError(f"depth must be >= 1, got {depth}")
    producer = _Producer(items, depth)
    thread = threading.Thread(target=producer.run, name="read-ahead", daemon=True)
    thread.start()
    try:
        yield producer.drawn()
    finally:
        producer.stopped.set()
        thread.join()
