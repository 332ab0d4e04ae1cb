"""open_recording and find_recordings on files written by the real writers and by other projects."""

from __future__ import annotations

import logging
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from rosbags.highlevel import AnyReader, AnyReaderError

from sacrum_data.errors import RecordingError
from sacrum_data.sources.bags import Recording, find_recordings, open_recording, stamp_ns
from tests.unit.sources.bagfactory import (
    CARTESIAN_POSE,
    NS_PER_S,
    START_NS,
    Builder,
    Container,
    break_metadata_qos,
    drop_definitions,
    make_sweep,
    sweep_messages,
    truncate_copy,
    write_recording,
    write_stub_definition_bag,
)

DATA = Path(__file__).resolve().parents[3] / ".." / "shared" / "data"
N_POSES = 300
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"


def write_sweep(
    folder: Path, container: Container, msgtype: str = POSE_STAMPED, n_poses: int = N_POSES
) -> Path:
    messages = sweep_messages(Builder(ros1=container.ros1), make_sweep(n_poses), msgtype=msgtype)
    return write_recording(folder, container.value, container, messages)


def read_stamps_and_x(recording: Recording, topic: str = "/pose") -> tuple[list[int], list[float], list[int]]:
    stamps, xs, log_times = [], [], []
    for _topic, log_time, message in recording.messages([topic]):
        stamps.append(stamp_ns(message.header))
        xs.append(float(message.pose.position.x))
        log_times.append(log_time)
    return stamps, xs, log_times


@pytest.mark.parametrize("container", list(Container))
def test_every_container_yields_the_written_poses(tmp_path: Path, container: Container) -> None:
    path = write_sweep(tmp_path, container)
    sweep = make_sweep(N_POSES)
    with open_recording(path) as recording:
        assert recording.path == path
        assert recording.topics["/pose"].msgtype == POSE_STAMPED
        assert recording.topics["/pose"].count == N_POSES
        stamps, xs, log_times = read_stamps_and_x(recording)
        assert recording.notes == []
    assert stamps == sweep.stamp_ns.tolist()
    assert log_times == (sweep.stamp_ns + 2_000_000).tolist()
    np.testing.assert_array_equal(xs, sweep.position_m[:, 0])


def test_ros1_profile_mcap_is_refused_by_rosbags_and_read_with_mcap_ros1(tmp_path: Path) -> None:
    path = write_sweep(tmp_path, Container.MCAP_ROS1, CARTESIAN_POSE)
    with pytest.raises(AnyReaderError, match="Profile is not ros2"), AnyReader([path]):
        pass
    with open_recording(path) as recording:
        assert recording.topics["/pose"].msgtype == CARTESIAN_POSE
        assert list(recording.field_types(CARTESIAN_POSE)) == ["pose", "redundancy"]
        message = next(recording.messages(["/pose"]))[2]
        assert stamp_ns(message.pose.header) == make_sweep(N_POSES).stamp_ns[0]
        assert message.redundancy.turn == 89


@pytest.mark.parametrize("container", [Container.BAG, Container.ROSBAG2_MCAP, Container.MCAP_ROS2])
def test_custom_type_definitions_come_from_the_recording(tmp_path: Path, container: Container) -> None:
    with open_recording(write_sweep(tmp_path, container, CARTESIAN_POSE)) as recording:
        assert recording.field_types(CARTESIAN_POSE) == {
            "pose": POSE_STAMPED,
            "redundancy": "iiwa_msgs/msg/RedundancyInformation",
        }
        assert recording.field_types("nav_msgs/msg/Path")["poses"] == f"{POSE_STAMPED}[]"  # stock
        assert recording.field_types("no_msgs/msg/Unknown") == {}


def test_truncated_mcap_recovers_complete_chunks_and_notes_the_loss(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    messages = sweep_messages(Builder(ros1=False), make_sweep(3000))
    full = write_recording(tmp_path, "full", Container.MCAP_ROS2, messages, chunk_size_bytes=16 * 1024)
    cut = truncate_copy(full, tmp_path / "cut.mcap", 0.6)
    with pytest.raises(AnyReaderError), AnyReader([cut]):
        pass
    with caplog.at_level(logging.WARNING), open_recording(cut) as recording:
        recovered = recording.topics["/pose"].count
        assert 1000 < recovered < 3000
        assert len(recording.notes) == 1
        assert f"recovered {recovered} messages" in recording.notes[0]
        assert "lost" in recording.notes[0]
        stamps, _, _ = read_stamps_and_x(recording)
    assert stamps == make_sweep(3000).stamp_ns[:recovered].tolist()
    assert any("cut off" in record.message for record in caplog.records)


def test_unclosed_rosbag2_folder_with_a_cut_last_file_is_read_file_by_file(tmp_path: Path) -> None:
    folder = tmp_path / "unclosed"
    folder.mkdir()
    first = write_sweep(tmp_path, Container.MCAP_ROS2, CARTESIAN_POSE)
    first.rename(folder / "unclosed_0.mcap")
    builder = Builder(ros1=False)
    later = sweep_messages(builder, make_sweep(3000, start_ns=START_NS + 10 * NS_PER_S), topic="/pose")
    full = write_recording(tmp_path, "second", Container.MCAP_ROS2, later, chunk_size_bytes=16 * 1024)
    truncate_copy(full, folder / "unclosed_1.mcap", 0.5)
    with open_recording(folder) as recording:
        recovered = recording.topics["/pose"].count - N_POSES
        assert 0 < recovered < 3000
        assert recording.topics["/pose"].msgtype == CARTESIAN_POSE  # the first file's type
        messages = list(recording.messages(["/pose"]))
        assert "has no metadata.yaml" in recording.notes[0]
        assert "is cut off" in recording.notes[1]
    assert len(messages) == N_POSES + recovered
    assert stamp_ns(messages[0][2].pose.header) == START_NS
    assert stamp_ns(messages[-1][2].header) == START_NS + 10 * NS_PER_S + (recovered - 1) * 10_000_000


def test_rosbag2_folder_whose_metadata_does_not_match_falls_back_to_the_storage_file(tmp_path: Path) -> None:
    path = write_sweep(tmp_path, Container.ROSBAG2_SQLITE3)
    break_metadata_qos(path)
    with AnyReader([path]) as reader:
        assert reader.topics["/pose"].msgcount == N_POSES
        assert sum(1 for _ in reader.messages()) == 0
    with open_recording(path) as recording:
        assert len(read_stamps_and_x(recording)[0]) == N_POSES
        assert "does not match its storage" in recording.notes[0]


def test_bag_without_definitions_is_read_with_the_default_typestore(tmp_path: Path) -> None:
    path = write_sweep(tmp_path, Container.ROSBAG2_SQLITE3)
    drop_definitions(path / f"{path.name}.db3")
    with pytest.raises(AnyReaderError, match="no type definitions"), AnyReader([path]):
        pass
    with open_recording(path) as recording:
        assert len(read_stamps_and_x(recording)[0]) == N_POSES
        assert recording.field_types(POSE_STAMPED) == {
            "header": "std_msgs/msg/Header",
            "pose": "geometry_msgs/msg/Pose",
        }


def test_embedded_definition_that_does_not_decode_falls_back_to_the_stock_one(tmp_path: Path) -> None:
    with open_recording(write_stub_definition_bag(tmp_path)) as recording:
        messages = [message for _, _, message in recording.messages(["/rosout"])]
        assert [m.msg for m in messages] == ["hello"] * 5
        assert any("stock definition" in note for note in recording.notes)


def test_bare_storage_files_and_folders_without_metadata(tmp_path: Path) -> None:
    folder = write_sweep(tmp_path, Container.ROSBAG2_MCAP)
    with open_recording(folder / f"{folder.name}.mcap") as recording:
        assert recording.topics["/pose"].count == N_POSES
    (folder / "metadata.yaml").unlink()
    with open_recording(folder) as recording:
        assert len(read_stamps_and_x(recording)[0]) == N_POSES
        assert "no metadata.yaml" in recording.notes[0]


def test_messages_of_an_unknown_topic_is_an_error(tmp_path: Path) -> None:
    with (
        open_recording(write_sweep(tmp_path, Container.BAG)) as recording,
        pytest.raises(
            RecordingError, match=r"Topics \['/nope'\] not found in .*bag\.bag'; topics: \['/pose'\]"
        ),
    ):
        next(recording.messages(["/nope"]))


def test_errors_name_the_file_and_what_is_wrong(tmp_path: Path) -> None:
    with pytest.raises(RecordingError, match=r"'.*missing.bag' does not exist"):
        open_recording(tmp_path / "missing.bag")
    (tmp_path / "video.mp4").write_bytes(b"x")
    with pytest.raises(RecordingError, match="not a ROS recording"):
        open_recording(tmp_path / "video.mp4")
    (tmp_path / "empty.mcap").write_bytes(b"")
    with pytest.raises(RecordingError, match=r"'.*empty.mcap' is empty \(0 bytes\)"):
        open_recording(tmp_path / "empty.mcap")
    (tmp_path / "garbage.bag").write_bytes(b"garbage" * 100)
    with pytest.raises(RecordingError, match=r"Cannot read '.*garbage.bag': File magic is invalid.*reindex"):
        open_recording(tmp_path / "garbage.bag")
    (tmp_path / "garbage.mcap").write_bytes(b"garbage" * 100)
    with pytest.raises(RecordingError, match=r"Cannot read '.*garbage.mcap': rosbags says .*; mcap says"):
        open_recording(tmp_path / "garbage.mcap")
    (tmp_path / "folder").mkdir()
    with pytest.raises(RecordingError, match=r"'.*folder' is not a ROS recording: a rosbag2 folder needs"):
        open_recording(tmp_path / "folder")


@pytest.mark.parametrize(
    ("container", "fraction"), [(Container.BAG, 0.6), (Container.ROSBAG2_SQLITE3, 0.999)]
)
def test_cut_bags_and_databases_are_errors_that_say_so(
    tmp_path: Path, container: Container, fraction: float
) -> None:
    written = write_sweep(tmp_path, container, n_poses=3000)
    source = written if written.is_file() else written / f"{written.name}.db3"
    cut = truncate_copy(source, tmp_path / f"cut{source.suffix}", fraction)
    with (
        pytest.raises(
            RecordingError, match=r"Cannot read '.*cut\.(bag|db3)': .*(damaged|malformed).*reindex"
        ),
        open_recording(cut) as recording,
    ):
        list(recording.messages(["/pose"]))


def test_recording_without_messages_is_an_error(tmp_path: Path) -> None:
    path = write_recording(tmp_path, "none", Container.ROSBAG2_SQLITE3, [])
    with pytest.raises(RecordingError, match=r"'.*none' holds no messages"):
        open_recording(path)


def test_find_recordings_lists_bags_mcaps_and_rosbag2_folders(tmp_path: Path) -> None:
    bag = write_sweep(tmp_path, Container.BAG)
    mcap = write_sweep(tmp_path, Container.MCAP_ROS2)
    rosbag2 = write_sweep(tmp_path, Container.ROSBAG2_SQLITE3)
    unclosed = write_sweep(tmp_path, Container.ROSBAG2_MCAP)
    (unclosed / "metadata.yaml").unlink()
    (tmp_path / ".hidden.bag").write_bytes(b"x")
    (tmp_path / "_old.mcap").write_bytes(b"x")
    (tmp_path / "sweep.mp4").write_bytes(b"x")
    (tmp_path / "session.yaml").write_text("subject: S01\n")
    assert find_recordings(tmp_path) == [bag, mcap, unclosed / "rosbag2_mcap.mcap", rosbag2]
    with pytest.raises(RecordingError, match=r"Subject folder '.*nope' does not exist"):
        find_recordings(tmp_path / "nope")


def test_stamp_ns_reads_both_header_flavours() -> None:
    ros2 = SimpleNamespace(stamp=SimpleNamespace(sec=12, nanosec=345))
    genpy = SimpleNamespace(stamp=SimpleNamespace(secs=12, nsecs=345))
    assert stamp_ns(ros2) == stamp_ns(genpy) == stamp_ns(ros2.stamp) == 12_000_000_345


@pytest.mark.realdata
@pytest.mark.skipif(not DATA.exists(), reason="../shared/data is absent")
def test_real_ros1_and_rosbag2_tf_examples_decode_identically() -> None:
    def read_tf(path: Path) -> list[tuple[str, int, str, str, float, float]]:
        with open_recording(path) as recording:
            assert {t: i.count for t, i in recording.topics.items()} == {"/tf": 517, "/tf_static": 1}
            return [
                (topic, stamp_ns(t.header), t.header.frame_id, t.child_frame_id, t.transform.translation.x,
                 t.transform.rotation.w)
                for topic, _, message in recording.messages(["/tf", "/tf_static"])
                for t in message.transforms
            ]  # fmt: skip

    ros1 = read_tf(DATA / "ros1" / "evo_tf_example.bag")
    assert ros1 == read_tf(DATA / "ros2" / "evo_tf_example")
    assert len(ros1) == 518


@pytest.mark.realdata
@pytest.mark.skipif(not DATA.exists(), reason="../shared/data is absent")
def test_real_nav2_mcap_topics() -> None:
    with open_recording(DATA / "ros2" / "evo_nav2_turtlebot.mcap") as recording:
        assert {t: (i.msgtype, i.count) for t, i in recording.topics.items()} == {
            "/amcl_pose": ("geometry_msgs/msg/PoseWithCovarianceStamped", 135),
            "/odom": ("nav_msgs/msg/Odometry", 2639),
            "/tf": ("tf2_msgs/msg/TFMessage", 5422),
            "/tf_static": ("tf2_msgs/msg/TFMessage", 1),
        }
        statics = [m for _, _, m in recording.messages(["/tf_static"])]
        assert len(statics[0].transforms) == 29
