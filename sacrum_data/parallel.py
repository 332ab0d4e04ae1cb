"""Work spread over processes, one item per task, with progress reported back to the caller.

Each worker is a spawned process with one pipe to the parent (no manager process, no semaphore, so
nothing in /dev/shm), started with SIGINT ignored (the parent handles Ctrl-C) and set to die with its
parent (Linux: `PR_SET_PDEATHSIG`; elsewhere a thread that watches the parent's pid). Whatever way the
parent leaves, normally, by an exception, Ctrl-C or SIGTERM (the CLI turns it into an exception), its
workers are stopped before it returns; when it is SIGKILLed, they are killed by the kernel.

Between items a process hands the memory its allocator holds free back to the system (glibc's
`malloc_trim`): else a worker's resident memory crept up over a cohort (decoder and resize threads
allocate in arenas of their own, and big arrays freed raise glibc's threshold for mapping them
apart), from 220 to 380 MiB after 16 `paper` subjects, its peak to 700 MiB where one subject alone
peaks at 630; trimmed, 250 and 630 MiB (docs/benchmarks.md, "Memory of a whole cohort").

Errors: an item's `SacrumDataError` (bad input) is its outcome in `run_each` and stops the run in
`run_parallel`; any other exception is a bug and stops either, raised in the parent with the worker's
traceback as its cause. A worker that dies on an item (killed, out of memory) fails that item alone.
"""

from __future__ import annotations

import ctypes
import functools
import multiprocessing as mp
import os
import pickle
import signal
import sys
import threading
import time
import traceback
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager, suppress
from multiprocessing.connection import Connection, wait
from typing import Any, TypeVar

from sacrum_data.errors import SacrumDataError
from sacrum_data.records import ItemProgress, Progress

Result = TypeVar("Result")
Task = Callable[[Any, ItemProgress | None], Result]
"""A picklable function of (item, progress callback) that does one item's work."""

_PR_SET_PDEATHSIG = 1
_PROGRESS = object()
"""What `_Worker.receive` returns for a progress message (the item is not done)."""
_STOP_WAIT_S = 5.0


class WorkerError(Exception):
    """The traceback of an exception raised in a worker process: the cause of that exception, re-raised in
    the parent (as `concurrent.futures` does), so both tracebacks are printed."""

    def __init__(self, text: str) -> None:
        super().__init__(text)
        self.text = text

    def __str__(self) -> str:
        return f'\n"""\n{self.text}"""'


def run_parallel(
    task: Task[Result], items: Sequence[Any], names: Sequence[str], *, jobs: int, on_progress: Progress | None
) -> list[Result]:
    """Run `task` on every item, in `jobs` processes (in this process when jobs is 1); results in order.

    The first exception (bad input or a bug) stops the run: the workers are stopped and it is raised here.
    """
    return _run(task, items, names, jobs=jobs, on_progress=on_progress, keep_going=False)


def run_each(
    task: Task[Result], items: Sequence[Any], names: Sequence[str], *, jobs: int, on_progress: Progress | None
) -> list[Result | SacrumDataError]:
    """Run `task` on every item like `run_parallel`, but an item that raises a SacrumDataError (bad input)
    has it as its outcome and the others go on; outcomes in item order.

    Raises:
        Exception: any other exception of a task (a bug), with the worker's traceback as its cause, after
            the workers were stopped.
    """
    return _run(task, items, names, jobs=jobs, on_progress=on_progress, keep_going=True)


def _run(
    task: Task[Result],
    items: Sequence[Any],
    names: Sequence[str],
    *,
    jobs: int,
    on_progress: Progress | None,
    keep_going: bool,
) -> list[Any]:
    if len(items) != len(names):
        raise ValueError(f"{len(items)} items but {len(names)} names")
    if jobs <= 1 or len(items) <= 1:
        outcomes_here = []
        for item, name in zip(items, names, strict=True):
            outcomes_here.append(_run_here(task, item, _bind(on_progress, name), keep_going))
            release_free_memory()
        return outcomes_here
    outcomes: dict[int, Any] = {}
    pending = deque(range(len(items)))
    with _pool(task, min(jobs, len(items))) as workers:
        for worker in workers:
            worker.assign(pending, items)
        while len(outcomes) < len(items):
            busy = [w for w in workers if w.index is not None]
            ready = wait([w.conn for w in busy] + [w.process.sentinel for w in busy])
            for worker in busy:
                if worker.index is None or not {worker.conn, worker.process.sentinel} & set(ready):
                    continue
                outcome = worker.receive(names[worker.index], on_progress)
                if outcome is _PROGRESS:
                    continue
                if isinstance(outcome, BaseException) and not (
                    keep_going and isinstance(outcome, SacrumDataError)
                ):
                    raise outcome
                outcomes[worker.index] = outcome
                worker.assign(pending, items)
    return [outcomes[i] for i in range(len(items))]


def _run_here(task: Task[Result], item: Any, progress: ItemProgress | None, keep_going: bool) -> Any:
    try:
        return task(item, progress)
    except SacrumDataError as error:
        if not keep_going:
            raise
        return error


def _bind(on_progress: Progress | None, name: str) -> ItemProgress | None:
    if on_progress is None:
        return None
    return lambda done, total: on_progress(name, done, total)


class _Worker:
    """One worker process, its end of the pipe, and the item it is on (None: idle)."""

    def __init__(self, context: Any, task: Task[Any]) -> None:
        self._context = context
        self._task = task
        self.index: int | None = None
        self.conn, self.process = self._start()

    def _start(self) -> tuple[Connection, Any]:
        parent_end, child_end = self._context.Pipe(duplex=True)
        process = self._context.Process(target=_worker_main, args=(child_end, self._task, os.getpid()))
        with _sigint_ignored():  # inherited through exec: Ctrl-C reaches the parent alone
            process.start()
        child_end.close()
        return parent_end, process

    def restart(self) -> None:
        self.conn.close()
        self.process.join()
        self.conn, self.process = self._start()

    def assign(self, pending: deque[int], items: Sequence[Any]) -> None:
        """Send the next pending item (a worker that died since its last item is replaced first)."""
        if not self.process.is_alive():
            self.restart()
        self.index = pending.popleft() if pending else None
        if self.index is not None:
            self.conn.send((items[self.index],))

    def receive(self, name: str, on_progress: Progress | None) -> Any:
        """The outcome of the worker's item once it is there, else `_PROGRESS` (progress was passed on)."""
        try:
            kind, *payload = self.conn.recv()
        except (EOFError, OSError):
            return self._died(name)
        if kind == "progress":
            if on_progress is not None:
                on_progress(name, *payload)
            return _PROGRESS
        if kind == "error":
            error, text = payload
            error.__cause__ = WorkerError(text)
            return error
        return payload[0]

    def _died(self, name: str) -> SacrumDataError:
        self.process.join()
        code = self.process.exitcode
        why = f"killed by signal {-code}" if code is not None and code < 0 else f"exit code {code}"
        hint = ": out of memory?" if code == -signal.SIGKILL else ""
        return SacrumDataError(f"{name}: the worker process died on it ({why}{hint}).")

    def stop(self, *, finished: bool) -> None:
        if finished:
            with suppress(OSError):
                self.conn.send(None)
            self.process.join(_STOP_WAIT_S)
        if self.process.is_alive():
            self.process.terminate()
            self.process.join(_STOP_WAIT_S)
        if self.process.is_alive():
            self.process.kill()
            self.process.join()
        self.conn.close()


@contextmanager
def _pool(task: Task[Any], n_workers: int) -> Iterator[list[_Worker]]:
    """`n_workers` started processes, stopped on the way out whatever happens (terminated unless done)."""
    context = mp.get_context("spawn")
    workers: list[_Worker] = []
    finished = False
    try:
        for _ in range(n_workers):
            workers.append(_Worker(context, task))
        yield workers
        finished = True
    finally:
        for worker in workers:
            worker.stop(finished=finished)


@contextmanager
def _sigint_ignored() -> Iterator[None]:
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def _worker_main(conn: Connection, task: Task[Any], parent_pid: int) -> None:
    """A worker's life: items from the pipe, each as a 1-tuple, until told to stop (None) or the pipe
    closes; back go ("progress", done, total), then ("done", result) or ("error", exception, traceback)."""
    _die_with_parent(parent_pid)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _init_worker()
    while True:
        try:
            message = conn.recv()
        except (EOFError, OSError):
            return
        if message is None:
            return
        try:
            result = task(message[0], lambda done, total: conn.send(("progress", done, total)))
            conn.send(("done", result))  # pickled before anything is sent: a result that fails is an error
        except Exception as error:
            conn.send(("error", *_picklable(error)))
        message = result = None  # the item and its result freed, so that the trim can return them
        release_free_memory()


def release_free_memory() -> bool:
    """Hand the memory the C allocator holds free back to the system (glibc's `malloc_trim(0)`: 36 ms for
    a heap with 480 MiB free in 1 MiB holes); False where the C library has none (macOS, musl, Windows)."""
    if not sys.platform.startswith("linux"):
        return False
    trim = getattr(_c_library(), "malloc_trim", None)
    if trim is None:
        return False
    trim(0)
    return True


@functools.cache
def _c_library() -> ctypes.CDLL:
    return ctypes.CDLL(None, use_errno=True)


def _picklable(error: Exception) -> tuple[Exception, str]:
    """The error and its traceback as text; a RuntimeError with its message if it does not survive the
    trip through the pipe (an exception whose arguments do not rebuild it)."""
    text = "".join(traceback.format_exception(error))
    try:
        pickle.loads(pickle.dumps(error))
    except Exception:
        return RuntimeError(f"{type(error).__name__}: {error} (could not be sent from the worker)"), text
    return error, text


def _die_with_parent(parent_pid: int) -> None:
    """Have the kernel kill this process when its parent dies (Linux), else watch the parent's pid."""
    if sys.platform.startswith("linux"):
        _c_library().prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    else:
        threading.Thread(target=_watch_parent, args=(parent_pid,), daemon=True).start()
    if os.getppid() != parent_pid:  # the parent died before the request was made
        os._exit(1)


def _watch_parent(parent_pid: int) -> None:
    while os.getppid() == parent_pid:
        time.sleep(1.0)
    os._exit(1)


def _init_worker() -> None:
    """One thread per worker process: the processes already use every core."""
    import cv2

    cv2.setNumThreads(1)
