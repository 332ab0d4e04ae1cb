"""run_each and run_parallel: outcomes in order, bad input per item, bugs stop the run with their
traceback, a dead worker fails its item alone, and workers die with their parent."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from dataclasses import dataclass
from pathlib import Path

import pytest

from sacrum_data.errors import RecordingError, SacrumDataError
from sacrum_data.parallel import WorkerError, release_free_memory, run_each, run_parallel
from sacrum_data.records import ItemProgress

NAMES = [f"S{i:02d}" for i in range(6)]


@dataclass(frozen=True)
class Square:
    """Squares its item; item 2 is bad input, item 4 a bug, item 5 kills its worker (when asked)."""

    bug: bool = False
    die: bool = False

    def __call__(self, item: int, progress: ItemProgress | None) -> int:
        if progress is not None:
            progress(1, 2)
        if item == 2:
            raise RecordingError(f"item {item} is bad")
        if item == 4 and self.bug:
            raise KeyError("a bug")
        if item == 5 and self.die:
            os.kill(os.getpid(), signal.SIGKILL)
        return item * item


_KEPT: list[bytearray] = []
"""Blocks a `Fragment` task keeps, between the ones it frees (in whichever process runs it)."""


def _resident_mib() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    raise AssertionError("no VmRSS")


@dataclass(frozen=True)
class Fragment:
    """Item "fragment" takes 256 MiB in 64 KiB blocks from the C heap, keeps every 16th and frees the rest
    (the heap holds them, between kept ones); "measure" does nothing. Both return the resident MiB."""

    def __call__(self, item: str, progress: ItemProgress | None) -> float:
        if item == "fragment":
            blocks = [bytearray(64 * 1024) for _ in range(4096)]
            _KEPT.extend(blocks[::16])
            del blocks
        return _resident_mib()


@pytest.mark.skipif(not sys.platform.startswith("linux") or not release_free_memory(), reason="glibc only")
@pytest.mark.parametrize("jobs", [1, 2])
def test_memory_freed_by_an_item_goes_back_before_the_next(jobs: int) -> None:
    # With 2 jobs each worker takes one "fragment" first, then a "measure".
    items = ["fragment", "measure"] if jobs == 1 else ["fragment", "fragment", "measure", "measure"]
    outcomes = run_parallel(Fragment(), items, NAMES[: len(items)], jobs=jobs, on_progress=None)
    _KEPT.clear()
    fragmented = [mib for item, mib in zip(items, outcomes, strict=True) if item == "fragment"]
    measured = [mib for item, mib in zip(items, outcomes, strict=True) if item == "measure"]
    assert max(measured) < min(fragmented) - 150, (fragmented, measured)


@pytest.mark.parametrize("jobs", [1, 2])
def test_each_item_gets_its_result_or_its_error_in_order(jobs: int) -> None:
    seen: list[tuple[str, int, int]] = []
    outcomes = run_each(Square(), list(range(6)), NAMES, jobs=jobs, on_progress=lambda *a: seen.append(a))
    assert [o for i, o in enumerate(outcomes) if i != 2] == [0, 1, 9, 16, 25]
    assert isinstance(outcomes[2], RecordingError)
    assert str(outcomes[2]) == "item 2 is bad"
    assert sorted(seen) == [(name, 1, 2) for name in NAMES]


@pytest.mark.parametrize("jobs", [1, 2])
def test_run_parallel_raises_the_first_bad_input(jobs: int) -> None:
    with pytest.raises(RecordingError, match="item 2 is bad"):
        run_parallel(Square(), list(range(6)), NAMES, jobs=jobs, on_progress=None)
    assert run_parallel(Square(), [0, 1, 3], NAMES[:3], jobs=jobs, on_progress=None) == [0, 1, 9]


def test_a_bug_stops_the_run_with_the_workers_traceback() -> None:
    with pytest.raises(KeyError, match="a bug") as info:
        run_each(Square(bug=True), list(range(6)), NAMES, jobs=2, on_progress=None)
    cause = info.value.__cause__
    assert isinstance(cause, WorkerError)
    assert 'raise KeyError("a bug")' in cause.text
    assert "test_parallel.py" in cause.text


def test_a_worker_that_dies_fails_its_item_and_the_others_go_on() -> None:
    outcomes = run_each(Square(die=True), list(range(6)), NAMES, jobs=2, on_progress=None)
    assert outcomes[:2] == [0, 1]
    assert outcomes[3:5] == [9, 16]
    assert isinstance(outcomes[5], SacrumDataError)
    assert str(outcomes[5]) == "S05: the worker process died on it (killed by signal 9: out of memory?)."


_SCRIPT = """
import os, sys, time
from sacrum_data.parallel import run_each

class Sleep:
    def __call__(self, item, progress):
        with open(os.path.join(sys.argv[1], str(os.getpid())), "w") as stream:
            stream.write(str(item))
        time.sleep(60)

if __name__ == "__main__":
    run_each(Sleep(), [0, 1], ["a", "b"], jobs=2, on_progress=None)
"""


def _alive(pid: int) -> bool:
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return text[text.rindex(")") + 2] not in "ZX"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_workers_die_with_a_sigkilled_parent(tmp_path: Path) -> None:
    script = tmp_path / "sleepers.py"
    script.write_text(textwrap.dedent(_SCRIPT))
    marks = tmp_path / "workers"
    marks.mkdir()
    parent = subprocess.Popen([sys.executable, str(script), str(marks)])
    deadline = time.monotonic() + 60
    while len(list(marks.iterdir())) < 2:
        assert parent.poll() is None
        assert time.monotonic() < deadline, "the workers did not start"
        time.sleep(0.1)
    workers = [int(p.name) for p in marks.iterdir()]
    for pid in [parent.pid, *workers]:
        assert "/dev/shm/" not in Path(f"/proc/{pid}/maps").read_text(), "a semaphore or shared memory"
    parent.kill()
    parent.wait()
    deadline = time.monotonic() + 10
    while any(_alive(p) for p in workers) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not [p for p in workers if _alive(p)]
