"""`sacrum-data ingest -j 2` of whole cohorts: it keeps going past a broken subject and a rerun retries
it alone; killed, it leaves no process, no semaphore and (unless SIGKILLed) no staging folder behind.

The cohorts repeat the three subjects of the session's `tiny_cohort` under other ids (symbolic links).
The kill checks read /proc (Linux), without psutil.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner

from sacrum_data.cli import app
from sacrum_data.dataset import open_dataset, validate_dataset, write_subjects
from tests.factories import TOOL_VERSION, build_grid, write_tiny
from tests.unit.sources.bagfactory import truncate_copy

runner = CliRunner()
FRAME_SIZE = "48x46"
SUBJECTS = [f"S{i:02d}" for i in range(1, 11)]


def _cohort(tiny_cohort: Path, raw: Path, ids: list[str]) -> Path:
    raw.mkdir(parents=True)
    for i, sid in enumerate(ids):
        (raw / sid).symlink_to(tiny_cohort / f"S0{i % 3 + 1}", target_is_directory=True)
    return raw


def _break_bag(subject: Path) -> None:
    """Make `subject` a real copy whose pose recording is cut at 30 % (rosbags' one MCAP chunk: no poses)."""
    source = subject.resolve()
    subject.unlink()
    shutil.copytree(source, subject)
    (mcap,) = subject.glob("rosbag2_*/*.mcap")
    truncate_copy(mcap, mcap, 0.3)


def _ingest(raw: Path, out: Path, *args: str) -> tuple[int, str, str]:
    result = runner.invoke(
        app, ["ingest", str(raw), "--out", str(out), "-q", "-j", "2", "--frame-size", FRAME_SIZE, *args]
    )
    assert "Traceback" not in result.output, result.output
    return result.exit_code, result.stdout, result.stderr


def test_a_broken_subject_of_ten_leaves_nine_written_and_a_rerun_retries_it(
    tiny_cohort: Path, tmp_path: Path
) -> None:
    raw = _cohort(tiny_cohort, tmp_path / "raw", SUBJECTS)
    _break_bag(raw / "S05")
    grids = tmp_path / "grids"
    code, stdout, stderr = _ingest(raw, grids)
    assert code == 1, stdout + stderr
    naming = [line for line in (stdout + stderr).splitlines() if "S05" in line]
    assert len(naming) == 1, stdout + stderr
    assert naming[0].startswith("error: S05: "), naming
    assert "holds no messages" in naming[0], naming
    assert "1 subject failed and is not in the dataset" in stderr
    written = open_dataset(grids)
    assert written.subject_ids == tuple(s for s in SUBJECTS if s != "S05")
    assert validate_dataset(grids) == []
    assert sorted(p.name for p in tmp_path.iterdir()) == ["grids", "raw"]

    shutil.rmtree(raw / "S05")
    (raw / "S05").symlink_to(tiny_cohort / "S02", target_is_directory=True)
    code, stdout, stderr = _ingest(raw, grids)
    assert code == 0, stdout + stderr
    assert f"unchanged, skipped: {', '.join(s for s in SUBJECTS if s != 'S05')}" in " ".join(stdout.split())
    again = open_dataset(grids)
    assert again.subject_ids == tuple(SUBJECTS)
    assert again.history[-1].subjects == ("S05",)
    assert again.history[-1].parent_version == written.version


def test_fail_fast_writes_nothing(tiny_cohort: Path, tmp_path: Path) -> None:
    raw = _cohort(tiny_cohort, tmp_path / "raw", SUBJECTS[:3])
    _break_bag(raw / "S02")
    code, stdout, stderr = _ingest(raw, tmp_path / "grids", "--fail-fast")
    assert code == 1
    assert stdout == ""
    assert stderr.startswith("error: "), stderr
    assert "holds no messages" in stderr
    assert stderr.count("\n") == 1, stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["raw"]


# --- killing it -------------------------------------------------------------------------------------


def _stat(pid: int) -> list[str] | None:
    """/proc/<pid>/stat's fields after the command name (state first), None when it is gone."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return text[text.rindex(")") + 2 :].split()


def _alive(pid: int) -> bool:
    fields = _stat(pid)
    return fields is not None and fields[0] not in ("Z", "X")


def _descendants(pid: int) -> list[int]:
    parents: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit() and (fields := _stat(int(entry.name))) is not None:
            parents.setdefault(int(fields[1]), []).append(int(entry.name))
    found, todo = [], [pid]
    while todo:
        children = [c for c in parents.get(todo.pop(), []) if _alive(c)]
        found += children
        todo += children
    return found


def _is_worker(pid: int) -> bool:
    try:
        return b"spawn_main" in Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return False


def _start_ingest(raw: Path, grids: Path) -> tuple[subprocess.Popen[bytes], list[int]]:
    """`sacrum-data ingest -j 2` in its own session, once both workers run; with its processes."""
    command = [sys.executable, "-c", "from sacrum_data.cli import main; main()"]
    command += ["ingest", str(raw), "--out", str(grids), "-q", "-j", "2", "--frame-size", FRAME_SIZE]
    # A shell's background job ignores SIGINT, and a Python started so raises no KeyboardInterrupt:
    # the child gets the default, as a terminal's command has.
    process = subprocess.Popen(
        command,
        stderr=subprocess.PIPE,
        start_new_session=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    deadline = time.monotonic() + 120
    while sum(_is_worker(p) for p in _descendants(process.pid)) < 2:
        assert process.poll() is None, process.stderr.read() if process.stderr else ""
        assert time.monotonic() < deadline, "the workers did not start"
        time.sleep(0.1)
    time.sleep(1.0)  # into their first subjects
    return process, _descendants(process.pid)


def _assert_all_gone(pids: list[int]) -> None:
    deadline = time.monotonic() + 15
    while any(_alive(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not [p for p in pids if _alive(p)], "processes outlived the killed ingest"


def _leftovers(grids: Path) -> list[str]:
    return sorted(p.name for p in grids.parent.iterdir() if p.name.startswith(f".{grids.name}."))


@pytest.mark.parametrize(
    ("how", "exit_code", "line"),
    [("SIGTERM to the parent", 143, "terminated"), ("SIGINT to the group (Ctrl-C)", 130, "interrupted")],
)
def test_terminated_or_interrupted_it_cleans_up_everything(
    tiny_cohort: Path, tmp_path: Path, how: str, exit_code: int, line: str
) -> None:
    raw = _cohort(tiny_cohort, tmp_path / "raw", SUBJECTS[:4])
    grids = tmp_path / "grids"
    process, pids = _start_ingest(raw, grids)
    assert len(pids) >= 2
    for pid in [process.pid, *pids]:
        assert "/dev/shm/" not in Path(f"/proc/{pid}/maps").read_text(), "a semaphore or shared memory"
    if how.startswith("SIGTERM"):
        process.send_signal(signal.SIGTERM)
    else:
        os.killpg(process.pid, signal.SIGINT)
    assert process.wait(timeout=60) == exit_code
    assert process.stderr is not None
    assert process.stderr.read().decode().strip() == line
    _assert_all_gone(pids)
    assert not grids.exists()
    assert _leftovers(grids) == []


def test_sigkilled_its_workers_die_and_the_next_write_removes_its_staging(
    tiny_cohort: Path, tmp_path: Path
) -> None:
    raw = _cohort(tiny_cohort, tmp_path / "raw", SUBJECTS[:4])
    grids = tmp_path / "grids"
    write_tiny(grids)  # an existing dataset (the kill comes long before its shape would matter)
    process, pids = _start_ingest(raw, grids)
    process.kill()
    process.wait(timeout=30)
    _assert_all_gone(pids)
    (staging,) = [name for name in _leftovers(grids) if ".staging-" in name]
    result = runner.invoke(app, ["info", str(grids)])
    assert result.exit_code == 0, result.output
    assert f"note: '{grids.parent / staging}' was left by a write that was killed" in result.output
    write_subjects(grids, [build_grid("S03", seed=3)], parameters={}, tool_version=TOOL_VERSION)
    assert _leftovers(grids) == []
    assert open_dataset(grids).subject_ids == ("S01", "S02", "S03")
