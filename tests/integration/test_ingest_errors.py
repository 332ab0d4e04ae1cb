"""`sacrum-data ingest` on bad input: one clear line, exit code 1, no traceback, the dataset untouched.

One good tiny subject is synthesised and ingested once per module. Each case copies it beside the
good one as `S02`, breaks one thing, and ingests the raw folder into a copy of that dataset; the
good subject is skipped as unchanged, the broken one must fail (listed as `error: S02: ...`, the run
keeps going) without touching a byte of the output.
"""

from __future__ import annotations

import os
import re
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from rosbags.highlevel import AnyReader
from typer.testing import CliRunner, Result

from sacrum_data.cli import app
from sacrum_data.ingest.sweeps import SweepConfig, find_sweeps
from sacrum_data.sources.bags import open_recording
from sacrum_data.sources.pose_candidates import find_pose_candidates
from sacrum_data.sources.poses import read_pose_track
from sacrum_data.synth.video_writer import GrabberVideoWriter, VideoCodec
from tests.unit.sources.bagfactory import Container, Message, truncate_copy, write_recording

runner = CliRunner()

POSE_TOPIC = "/robot/probe_pose"
FRAME_SIZE = "48x46"
"""Small stored frames: the errors do not depend on the size, and the dataset stays small to compare."""
NS_PER_S = 1_000_000_000

Snapshot = dict[str, bytes]


# --- fixtures ------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def good_raw(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A raw folder with one good tiny subject, S01 (video, sidecar, rosbag2 MCAP folder)."""
    raw = tmp_path_factory.mktemp("good") / "raw"
    result = runner.invoke(
        app, ["synth", str(raw), "--subjects", "1", "--preset", "tiny", "--seed", "1", "--jobs", "1", "-q"]
    )
    assert result.exit_code == 0, result.output
    return raw


@pytest.fixture(scope="module")
def good_grids(good_raw: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The good subject ingested: a dataset holding S01."""
    grids = tmp_path_factory.mktemp("grids") / "grids"
    result = _ingest(good_raw, grids)
    assert result.exit_code == 0, result.output
    return grids


@pytest.fixture(scope="module")
def good_snapshot(good_grids: Path) -> Snapshot:
    return _snapshot(good_grids.parent)


@dataclass
class Case:
    """A raw folder (good S01 plus S02 to break) and a copy of the good dataset to ingest into."""

    raw: Path
    subject: Path
    grids: Path
    expected: Snapshot

    def ingest(self, *args: str) -> Result:
        return _ingest(self.raw, self.grids, *args)

    def assert_fails(self, *words: str, args: tuple[str, ...] = ()) -> str:
        """Ingest; check S02's one-line reason, exit code 1 and the untouched dataset; return the line."""
        result = self.ingest(*args)
        line = _assert_one_line_error(result, "error: S02: ", *words)
        assert "1 subject failed and is not in the dataset" in result.stderr, result.output
        assert "unchanged, skipped: S01" in result.stdout, result.output
        assert _snapshot(self.grids.parent) == self.expected, "a failed ingest changed the dataset"
        return line


@pytest.fixture
def case(good_raw: Path, good_grids: Path, good_snapshot: Snapshot, tmp_path: Path) -> Case:
    raw = tmp_path / "raw"
    raw.mkdir()
    (raw / "S01").symlink_to(good_raw / "S01", target_is_directory=True)
    subject = raw / "S02"
    shutil.copytree(good_raw / "S01", subject)
    out = tmp_path / "out"
    out.mkdir()
    shutil.copytree(good_grids, out / "grids")
    return Case(raw, subject, out / "grids", good_snapshot)


# --- helpers -------------------------------------------------------------------------------------


def _ingest(raw: Path, grids: Path, *args: str) -> Result:
    return runner.invoke(
        app, ["ingest", str(raw), "--out", str(grids), "-q", "--jobs", "1", "--frame-size", FRAME_SIZE, *args]
    )


def _snapshot(root: Path) -> Snapshot:
    """Every file below `root` (relative path -> bytes), empty folders included."""
    found: Snapshot = {}
    for path in sorted(root.rglob("*")):
        key = str(path.relative_to(root))
        found[key] = path.read_bytes() if path.is_file() else b"<dir>"
    return found


def _assert_one_line_error(result: Result, *words: str) -> str:
    """Exit code 1 from the CLI's own error handling, one `error:` line (on stderr), no traceback;
    return it. An error of the whole run is all the output; a subject's failure follows the summary."""
    output = result.output
    assert "Traceback" not in output, output
    assert isinstance(result.exception, SystemExit), (result.exception, output)
    assert result.exit_code == 1, output
    lines = [line for line in output.splitlines() if line.startswith("error: ")]
    assert len(lines) == 1, output
    assert lines[0] in result.stderr.splitlines(), "the error goes to stderr"
    if not lines[0].startswith("error: S02: "):
        assert output.strip() == lines[0], output
    for word in words:
        assert word in lines[0], f"{word!r} not in {lines[0]!r}"
    return lines[0]


def _video(subject: Path) -> Path:
    (video,) = subject.glob("capture_*.mp4")
    return video


def _sidecar(subject: Path) -> Path:
    (sidecar,) = subject.glob("capture_*.timestamps.csv")
    return sidecar


def _bag(subject: Path) -> Path:
    (folder,) = subject.glob("rosbag2_*")
    return folder


def _read_bag(folder: Path) -> list[Message]:
    """Every message of a recording, decoded by rosbags (mutable: edit `data` in place)."""
    with AnyReader([folder]) as reader:
        return [
            Message(c.topic, c.msgtype, t, reader.deserialize(raw, c.msgtype))
            for c, t, raw in reader.messages()
        ]


def _rewrite_bag(subject: Path, edit: Callable[[list[Message]], list[Message]]) -> None:
    """Replace the subject's rosbag2 folder by an edited copy of the same name (rosbags' writer)."""
    folder = _bag(subject)
    messages = edit(_read_bag(folder))
    shutil.rmtree(folder)
    write_recording(folder.parent, folder.name, Container.ROSBAG2_MCAP, messages)


def _poses(messages: list[Message]) -> list[Message]:
    return [m for m in messages if m.topic == POSE_TOPIC]


def _stamp_ns(message: Message) -> int:
    stamp = message.data.header.stamp
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def _set_stamp(message: Message, stamp_ns: int) -> None:
    message.data.header.stamp.sec, message.data.header.stamp.nanosec = divmod(stamp_ns, NS_PER_S)


def _write_sidecar(path: Path, stamps: list[int]) -> None:
    path.write_text("frame_index,timestamp_ns\n" + "".join(f"{i},{t}\n" for i, t in enumerate(stamps)))


def _read_sidecar(path: Path) -> list[int]:
    return [int(line.split(",")[1]) for line in path.read_text().splitlines()[1:]]


def _flat(text: str) -> str:
    return re.sub(r"\s+", " ", text)


# --- finding the files -----------------------------------------------------------------------------


def test_raw_folder_missing(case: Case) -> None:
    result = _ingest(case.raw / "nowhere", case.grids)
    _assert_one_line_error(result, "nowhere", "does not exist")
    assert _snapshot(case.grids.parent) == case.expected


def test_no_video(case: Case) -> None:
    _video(case.subject).unlink()
    case.assert_fails("S02", "No video")


def test_no_pose_recording(case: Case) -> None:
    shutil.rmtree(_bag(case.subject))
    case.assert_fails("S02", "No pose recording")


def test_several_videos(case: Case) -> None:
    video = _video(case.subject)
    shutil.copy(video, video.with_name("capture_2.mp4"))
    case.assert_fails("S02", "several videos", video.name, "capture_2.mp4", "video: NAME")


def test_unknown_session_key_suggests_the_near_one(case: Case) -> None:
    (case.subject / "session.yaml").write_text(f"pose_topc: {POSE_TOPIC}\n")
    case.assert_fails("session.yaml", "S02", "pose_topc", "Did you mean 'pose_topic'?")


def test_message_types_that_do_not_parse(case: Case) -> None:
    (case.subject / "session.yaml").write_text(
        "message_types:\n  iiwa_msgs/CartesianPose: 'geometry_msgs/PoseStamped[ pose'\n"
    )
    case.assert_fails("S02", "session.yaml", "iiwa_msgs/msg/CartesianPose", "does not parse")
    result = runner.invoke(app, ["inspect", str(case.subject)])
    _assert_one_line_error(result, "session.yaml", "iiwa_msgs/msg/CartesianPose", "does not parse")


def test_message_types_naming_an_undefined_type(case: Case) -> None:
    (case.subject / "session.yaml").write_text(
        "message_types:\n  iiwa_msgs/CartesianPose: |\n"
        "    geometry_msgs/PoseStamped pose\n    RedundancyInformation redundancy\n"
    )
    case.assert_fails("S02", "session.yaml", "'iiwa_msgs/msg/RedundancyInformation'", "add its .msg text")


def test_crop_outside_the_frame(case: Case) -> None:
    (case.subject / "session.yaml").write_text("crop: [700, 500, 300, 300]\n")
    case.assert_fails("S02", "crop", "800 x 600")


# --- the video ---------------------------------------------------------------------------------------


def test_empty_video(case: Case) -> None:
    video = _video(case.subject)
    video.write_bytes(b"")
    case.assert_fails(video.name, "empty")


def test_video_cut_in_the_middle(case: Case) -> None:
    video = _video(case.subject)
    data = video.read_bytes()
    video.write_bytes(data[: len(data) // 2])
    case.assert_fails(video.name, "cannot be read", "truncated", "re-export it")


def test_video_with_garbage_inside(case: Case) -> None:
    video = _video(case.subject)
    data = bytearray(video.read_bytes())
    middle = len(data) // 2
    data[middle : middle + len(data) // 4] = np.random.default_rng(0).bytes(len(data) // 4)
    video.write_bytes(bytes(data))
    case.assert_fails(video.name, "not a readable video", "re-export it")


def test_no_usable_clock_offset(case: Case) -> None:
    """No sidecar and a video of noise: image motion says nothing about when the sweeps were."""
    video = _video(case.subject)
    n_frames = len(_read_sidecar(_sidecar(case.subject)))
    _sidecar(case.subject).unlink()
    video.unlink()
    rng = np.random.default_rng(0)
    with GrabberVideoWriter(video, VideoCodec.H264, size_px=(64, 48)) as writer:
        for _ in range(n_frames):
            writer.write(rng.integers(0, 256, (48, 64), dtype=np.uint8))
    (case.subject / "session.yaml").write_text("crop: [0, 0, 64, 48]\n")  # else the crop fails first
    case.assert_fails(video.name, "image motion", "timestamps.csv", "video_start_ns", "--accept-sync")


# --- the timestamps sidecar ------------------------------------------------------------------------


def test_sidecar_with_a_bad_line(case: Case) -> None:
    sidecar = _sidecar(case.subject)
    lines = sidecar.read_text().splitlines()
    lines[99] = "98,not-a-time"
    sidecar.write_text("\n".join(lines) + "\n")
    case.assert_fails(sidecar.name, "line 100", "not-a-time")


def test_sidecar_shorter_than_the_video(case: Case) -> None:
    sidecar = _sidecar(case.subject)
    stamps = _read_sidecar(sidecar)
    _write_sidecar(sidecar, stamps[:-100])
    case.assert_fails(sidecar.name, f"{len(stamps) - 100} timestamps", f"{len(stamps)} frames")


def test_bin_short_of_frames(case: Case) -> None:
    """Frame times stretched to five times their spacing, as from a grabber at a fifth of the rate:
    every sweep gets a fifth of the frames and loses its ends, and bins have fewer than 5 even past
    their edges, counting the frames that look like repeats. At a third of the rate those fill the
    short bins, which are flagged."""
    sidecar = _sidecar(case.subject)
    stamps = _read_sidecar(sidecar)
    _write_sidecar(sidecar, [stamps[0] + 5 * (t - stamps[0]) for t in stamps])
    case.assert_fails(
        "S02", "fewer than 5 frames within 0.5 segment of their edges, repeats included", "--allow-repeat"
    )
    _write_sidecar(sidecar, [stamps[0] + 3 * (t - stamps[0]) for t in stamps])
    result = case.ingest()
    assert result.exit_code == 0, result.output
    bins = pd.read_parquet(case.grids / "bins.parquet")
    subjects = pd.read_parquet(case.grids / "subjects.parquet")
    s02 = subjects[subjects.subject_id == "S02"].iloc[0]
    repeated = int(bins[bins.subject_id == "S02"].repeated.sum())
    assert repeated > 0
    assert s02.frames_per_bin_repeated == repeated
    assert "repeated-frames" in list(s02["flags"])
    assert not bins[bins.subject_id == "S01"].repeated.any()
    info = runner.invoke(app, ["info", str(case.grids)])
    assert info.exit_code == 0, info.output
    assert f"{repeated} bins hold repeated frames (too few distinct ones), in S02" in info.stdout, info.output


def test_a_pose_gap_leaves_a_bin_short_which_takes_frames_past_its_edges(case: Case) -> None:
    """Poses missing over the middle of bin (5, 7) (as in a real recording's gap): its frames there have
    no pose. --strict-bins refuses the subject; by default the bin takes the nearest frames of its
    sweep just past its edges, and the summary and bins.parquet say so."""
    frames = pd.read_parquet(case.grids / "frames.parquet")
    bins = pd.read_parquet(case.grids / "bins.parquet")
    stored = np.sort(frames[(frames.row == 5) & (frames.col == 7)].timestamp_ns.to_numpy())
    n_frames = int(bins[(bins.row == 5) & (bins.col == 7)].n_candidates.iloc[0])
    half_ns = (n_frames - 3) * int(np.median(np.diff(stored))) // 2  # leaves about 3 frames posed
    centre_ns = int(stored.mean())
    _rewrite_bag(
        case.subject,
        lambda messages: [
            m for m in messages if m.topic != POSE_TOPIC or abs(_stamp_ns(m) - centre_ns) > half_ns
        ],
    )
    gap = ("--max-pose-gap-ms", "60")  # below the gap, above the poses' 10 ms spacing
    case.assert_fails("S02", r"(5,7)", "--strict-bins", args=(*gap, "--strict-bins"))
    result = case.ingest(*gap)
    assert result.exit_code == 0, result.output
    found = re.search(r"S02: 1 bin takes frames past its edge \(max (\d+\.\d) mm\)", result.stdout)
    assert found, result.output
    after = pd.read_parquet(case.grids / "bins.parquet")
    short = after[(after.subject_id == "S02") & (after.row == 5) & (after.col == 7)].iloc[0]
    assert short.n_candidates < 5
    assert short.frames_outside == 5 - short.n_candidates
    segment_mm = 120.0 / 15  # the tiny preset's sweeps
    assert 0.0 < short.outside_mm <= segment_mm / 2
    assert float(found.group(1)) == pytest.approx(short.outside_mm, abs=0.05)
    assert int((after.frames_outside > 0).sum()) == 1
    subjects = pd.read_parquet(case.grids / "subjects.parquet")
    assert "frames-past-edge" in list(subjects[subjects.subject_id == "S02"]["flags"].iloc[0])


# --- the pose recording ----------------------------------------------------------------------------


def test_truncated_bag(case: Case) -> None:
    """rosbags writes the whole recording as one MCAP chunk: cut at 30 %, nothing can be recovered."""
    (mcap,) = _bag(case.subject).glob("*.mcap")
    truncate_copy(mcap, mcap, 0.3)
    case.assert_fails(_bag(case.subject).name, "holds no messages", "cut off", "recovered 0 messages")


def test_truncated_mcap_with_small_chunks(case: Case) -> None:
    """A bare MCAP in 64 KiB chunks cut at 30 %: the complete chunks are read, the sweeps are too few,
    and the error says why."""
    folder = _bag(case.subject)
    messages = _read_bag(folder)
    shutil.rmtree(folder)
    mcap = write_recording(case.subject, "poses", Container.MCAP_ROS2, messages, chunk_size_bytes=64 * 1024)
    truncate_copy(mcap, mcap, 0.3)
    case.assert_fails("poses.mcap", "sweeps, expected 11", "cut off", "is lost")


def test_several_moving_pose_topics(case: Case) -> None:
    def add_command_topic(messages: list[Message]) -> list[Message]:
        commands = [
            Message("/robot/command_pose", m.msgtype, m.log_time_ns, m.data) for m in _poses(messages)
        ]
        return sorted([*messages, *commands], key=lambda m: m.log_time_ns)

    _rewrite_bag(case.subject, add_command_topic)
    case.assert_fails(POSE_TOPIC, "/robot/command_pose", "--pose-topic")


@pytest.mark.parametrize("quaternion", [(np.nan, 0.0, 0.0, 1.0), (0.0, 0.0, 0.0, 0.0)], ids=["nan", "zero"])
def test_invalid_quaternion(case: Case, quaternion: tuple[float, float, float, float]) -> None:
    def break_one(messages: list[Message]) -> list[Message]:
        orientation = _poses(messages)[1234].data.pose.orientation
        orientation.x, orientation.y, orientation.z, orientation.w = quaternion
        return messages

    _rewrite_bag(case.subject, break_one)
    case.assert_fails(POSE_TOPIC, "quaternion", "#1234")


def test_stamps_going_backwards(case: Case) -> None:
    def jump_back(messages: list[Message]) -> list[Message]:
        poses = _poses(messages)
        for k in range(100, len(poses), 50):  # a clock that jumps back 1 s, 2 % of the time
            _set_stamp(poses[k], _stamp_ns(poses[k]) - NS_PER_S)
        return messages

    _rewrite_bag(case.subject, jump_back)
    case.assert_fails(POSE_TOPIC, "go backwards", "not a usable clock")


def test_too_many_frames_without_pose(case: Case) -> None:
    """A 2 s hole in the middle of every sweep: the sweeps are still found, a quarter of the frames
    have no pose."""
    with open_recording(_bag(case.subject)) as bag:
        (candidate,) = [c for c in find_pose_candidates(bag) if c.topic == POSE_TOPIC]
        layout = find_sweeps(read_pose_track(bag, candidate), SweepConfig())
    holes = [
        ((s.start_ns + s.end_ns) // 2 - NS_PER_S, (s.start_ns + s.end_ns) // 2 + NS_PER_S)
        for s in layout.sweeps
    ]

    def cut_holes(messages: list[Message]) -> list[Message]:
        return [
            m for m in messages if m.topic != POSE_TOPIC or not any(a <= _stamp_ns(m) <= b for a, b in holes)
        ]

    _rewrite_bag(case.subject, cut_holes)
    case.assert_fails("S02", "no pose within 500 ms", "--max-pose-gap-ms")


def test_wrong_sweep_count(case: Case) -> None:
    case.assert_fails("Found 11 sweeps, expected 9", "--sweeps 11", args=("--sweeps", "9"))


def test_duplicate_stamps_are_dropped_with_a_note(case: Case) -> None:
    def repeat_stamps(messages: list[Message]) -> list[Message]:
        poses = _poses(messages)
        for k in range(100, len(poses), 400):
            _set_stamp(poses[k], _stamp_ns(poses[k - 1]))
        return messages

    _rewrite_bag(case.subject, repeat_stamps)
    result = case.ingest()
    assert result.exit_code == 0, result.output
    output = _flat(result.output)
    assert re.search(r"S02: /robot/probe_pose: dropped \d+ messages with a repeated header stamp", output), (
        output
    )
    assert "unchanged, skipped: S01" in output
    frames = "grids/frames/S01.npz"
    assert _snapshot(case.grids.parent)[frames] == case.expected[frames]


# --- the other commands ------------------------------------------------------------------------


@pytest.mark.parametrize("command", [[], ["synth"], ["ingest"], ["inspect"], ["info"], ["validate"]])
def test_help(command: list[str]) -> None:
    result = runner.invoke(app, [*command, "--help"])
    assert result.exit_code == 0, result.output
    assert "Usage" in result.output


def test_inspect_good_subject(good_raw: Path) -> None:
    result = runner.invoke(app, ["inspect", str(good_raw / "S01")])
    assert result.exit_code == 0, result.output
    candidate = rf"{POSE_TOPIC}\s+geometry_msgs/msg/PoseStamped\s+\d+ msgs\s+100.0 Hz\s+moving"
    assert re.search(candidate, result.output), result.output
    assert len(re.findall(r"^  sweep row \d+: ", result.output, flags=re.MULTILINE)) == 11, result.output
    assert "problem" not in result.output
    # The latency the sidecar's times were moved back by, from the image's motion at the sweeps' edges,
    # and the image's slide's estimate beside it (the truth: how long before its capture each frame's
    # image was acquired).
    found = re.search(
        r"latency: (-?\d+) ms, estimated from the image's motion at the sweeps' edges; the image's slide "
        r"puts the images (-?\d+) ms before the recorded times",
        result.output,
    )
    assert found, result.output
    truth = pd.read_parquet(good_raw / "_truth" / "S01" / "frames.parquet")
    expected_ms = np.median(truth.capture_ns - truth.acquisition_ns) * 1e-6
    assert abs(int(found[1]) - expected_ms) < 15, (found[1], expected_ms)
    assert abs(int(found[2]) - expected_ms) < 10, (found[2], expected_ms)


def test_inspect_bad_subject(case: Case) -> None:
    (case.subject / "session.yaml").write_text("sweeps: 9\n")
    result = runner.invoke(app, ["inspect", str(case.subject)])
    assert result.exit_code == 1, result.output
    assert "Traceback" not in result.output
    (problem,) = [line for line in result.output.splitlines() if "problem:" in line]
    assert "Found 11 sweeps, expected 9" in problem


def test_info_and_validate_good_dataset(good_grids: Path) -> None:
    result = runner.invoke(app, ["info", str(good_grids)])
    assert result.exit_code == 0, result.output
    assert "1 subjects" in result.output
    assert "S01: split -, clock timestamps-csv" in result.output
    result = runner.invoke(app, ["validate", str(good_grids)])
    assert result.exit_code == 0, result.output
    assert result.output.strip().endswith(": valid"), result.output


def test_validate_names_a_flipped_byte(good_grids: Path, tmp_path: Path) -> None:
    grids = tmp_path / "grids"
    shutil.copytree(good_grids, grids)
    frames = grids / "frames" / "S01.npz"
    data = bytearray(frames.read_bytes())
    data[len(data) // 2] ^= 0xFF
    frames.write_bytes(bytes(data))
    result = runner.invoke(app, ["validate", str(grids)])
    assert result.exit_code == 1, result.output
    assert "Traceback" not in result.output
    assert "frames/S01.npz" in result.stderr, result.output


# --- keep going, fail fast, and the output folder ---------------------------------------------------


def test_fail_fast_stops_at_the_failure_with_one_line(case: Case) -> None:
    _video(case.subject).unlink()
    result = case.ingest("--fail-fast")
    line = _assert_one_line_error(result, "No video", "S02")
    assert not line.startswith("error: S02: "), "--fail-fast reports the error itself, not a list"
    assert _snapshot(case.grids.parent) == case.expected


def test_an_unreadable_input_fails_its_subject_in_one_line(
    case: Case, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A video without read permission (simulated: the tests may run as root, who reads everything)."""
    from sacrum_data.dataset import hash_file as real_hash

    video = _video(case.subject)

    def refusing_hash(path: Path) -> str:
        if path == video:
            raise PermissionError(13, "Permission denied", str(path))
        return real_hash(path)

    monkeypatch.setattr("sacrum_data.dataset.rows.hash_file", refusing_hash)
    case.assert_fails("cannot read", str(case.subject), "Permission denied", video.name)


def test_out_that_is_a_file(case: Case) -> None:
    out = case.grids.parent / "a-file"
    out.write_text("mine")
    _assert_one_line_error(_ingest(case.raw, out), "a-file", "is not a sacrum-nav grid dataset")
    assert out.read_text() == "mine"


def test_out_inside_the_raw_folder_is_refused(case: Case) -> None:
    result = _ingest(case.raw, case.raw / "grids")
    _assert_one_line_error(result, "is inside the raw folder", "--out")
    assert sorted(p.name for p in case.raw.iterdir()) == ["S01", "S02"]


def _refuses_files(folder: Path) -> bool:
    try:
        (folder / ".probe").touch()
    except OSError:
        return True
    (folder / ".probe").unlink()
    return False


@pytest.mark.skipif(not _refuses_files(Path("/sys")), reason="needs a folder no one may write: /sys")
def test_an_output_that_cannot_be_written_is_found_before_any_subject(
    case: Case, monkeypatch: pytest.MonkeyPatch
) -> None:
    def no_ingest(*args: object, **kwargs: object) -> None:
        raise AssertionError("a subject was ingested before the output was found unwritable")

    monkeypatch.setattr("sacrum_data.ingest.pipeline.ingest_subject", no_ingest)
    result = _ingest(case.raw, Path("/sys/grids"), "--force")
    _assert_one_line_error(result, "Permission denied", "/sys/grids", "cannot be created")


def test_a_second_writer_fails_in_one_line(case: Case, monkeypatch: pytest.MonkeyPatch) -> None:
    from sacrum_data.dataset import lock

    monkeypatch.setattr(lock, "WAIT_S", 0.2)
    with lock.write_lock(case.grids):
        result = case.ingest()
    _assert_one_line_error(result, "is being written by another process", f"pid {os.getpid()}")
    assert _snapshot(case.grids.parent) == case.expected


def test_a_killed_writes_staging_folder_is_reported_then_removed(case: Case) -> None:
    left = case.grids.parent / ".grids.staging-20260101T000000-deadbeef"
    (left / "frames").mkdir(parents=True)
    for command in ("info", "validate"):
        result = runner.invoke(app, [command, str(case.grids)])
        assert result.exit_code == 0, result.output
        assert f"note: '{left}' was left by a write that was killed" in result.output
    _video(case.subject).unlink()
    case.ingest()  # S02 fails and nothing is written: the leftover goes all the same
    assert not left.exists()
    assert sorted(p.name for p in case.grids.parent.iterdir()) == ["grids"]
