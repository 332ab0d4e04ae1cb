"""Progress bars for long commands: one bar per subject, fed by the library's callbacks."""

from __future__ import annotations

from types import TracebackType

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TaskID, TextColumn, TimeElapsedColumn


class SubjectProgress:
    """A bar per subject, created on the subject's first update; silent when `quiet`."""

    def __init__(self, *, quiet: bool, unit: str) -> None:
        self._unit = unit
        self._tasks: dict[str, TaskID] = {}
        self._progress: Progress | None = None
        if not quiet:
            self._progress = Progress(
                TextColumn("{task.description:>6}"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn(unit),
                TimeElapsedColumn(),
                console=Console(stderr=True),
                transient=False,
            )

    def __enter__(self) -> SubjectProgress:
        if self._progress is not None:
            self._progress.start()
        return self

    def __exit__(
        self, kind: type[BaseException] | None, error: BaseException | None, trace: TracebackType | None
    ) -> None:
        if self._progress is not None:
            self._progress.stop()

    def update(self, subject: str, done: int, total: int) -> None:
        """Move `subject`'s bar to `done` of `total`."""
        if self._progress is None:
            return
        if subject not in self._tasks:
            self._tasks[subject] = self._progress.add_task(subject, total=total)
        self._progress.update(self._tasks[subject], completed=done, total=total)
