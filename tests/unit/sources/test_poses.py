"""Pose candidates, their selection and pose tracks, on recordings written by the real writers."""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pytest

from sacrum_data.errors import ConfigError, RecordingError
from sacrum_data.records import PoseCandidate, PoseKind, PoseTrack
from sacrum_data.sources.bags import open_recording, parse_message_types
from sacrum_data.sources.poses import find_pose_candidates, read_pose_track, select_pose_candidate
from tests.unit.sources.bagfactory import (
    CARTESIAN_POSE,
    IIWA_MSGS,
    LEGACY_TF_MSGTYPE,
    NS_PER_S,
    START_NS,
    TF_MSGTYPE,
    Builder,
    Container,
    Message,
    Sweep,
    drop_definitions,
    make_sweep,
    sweep_messages,
    truncate_copy,
    write_recording,
)

DATA = Path(__file__).resolve().parents[3] / ".." / "shared" / "data"
N_POSES = 300
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
STATIC_OFFSET_M = (0.1, 0.0, 0.0)
STATIC_ROTATION = (np.sin(np.pi / 4), 0.0, 0.0, np.cos(np.pi / 4))  # 90 deg about x
Array = npt.NDArray[np.float64]


def hamilton(q1: Array, q2: Array) -> Array:
    """Quaternion products (x, y, z, w), row by row."""
    x1, y1, z1, w1 = np.moveaxis(np.atleast_2d(q1), -1, 0)
    x2, y2, z2, w2 = np.moveaxis(np.atleast_2d(q2), -1, 0)
    return np.stack(
        [
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
        ],
        axis=-1,
    )


def rotate(q: Array, vector: Array) -> Array:
    """Rotate (N, 3) or (3,) vectors by (N, 4) unit quaternions."""
    conjugate = q * np.array([-1.0, -1.0, -1.0, 1.0])
    pure = np.hstack([np.broadcast_to(vector, (len(q), 3)), np.zeros((len(q), 1))])
    return hamilton(hamilton(q, pure), conjugate)[:, :3]


def assert_same_rotation(actual: Array, expected: Array) -> None:
    np.testing.assert_allclose(np.abs(np.sum(actual * expected, axis=1)), 1.0, atol=1e-9)


def read_track(path: Path, topic: str | None = None, frames: tuple[str, str] | None = None) -> PoseTrack:
    with open_recording(path) as recording:
        candidates = find_pose_candidates(recording)
        chosen = select_pose_candidate(candidates, topic=topic, frames=frames, path=path)
        return read_pose_track(recording, chosen)


def write_messages(folder: Path, name: str, container: Container, messages: list[Message]) -> Path:
    return write_recording(folder, name, container, sorted(messages, key=lambda m: m.log_time_ns))


def write_sweep(
    folder: Path,
    container: Container,
    msgtype: str = POSE_STAMPED,
    topic: str = "/pose",
    sweep: Sweep | None = None,
) -> Path:
    sweep = sweep or make_sweep(N_POSES)
    builder = Builder(ros1=container.ros1)
    messages = sweep_messages(builder, sweep, topic=topic, msgtype=msgtype)
    return write_messages(folder, container.value, container, messages)


def tf_messages(builder: Builder, sweep: Sweep, msgtype: str = TF_MSGTYPE) -> list[Message]:
    """base->flange moving on /tf; flange->probe and flange->camera on /tf_static (stamped 256 s early)."""
    static_stamp = START_NS - 256 * NS_PER_S
    statics = [
        builder.transform_stamped(static_stamp, "flange", "probe", STATIC_OFFSET_M, STATIC_ROTATION),
        builder.transform_stamped(static_stamp, "flange", "camera", (0.0, 0.05, 0.0), (0.0, 0.0, 0.0, 1.0)),
    ]
    messages = [Message("/tf_static", msgtype, START_NS, builder.tf_message(statics, msgtype))]
    rows = zip(
        sweep.stamp_ns.tolist(), sweep.position_m.tolist(), sweep.orientation_xyzw.tolist(), strict=True
    )
    for stamp, position, orientation in rows:
        moving = builder.transform_stamped(stamp, "base", "flange", position, orientation)
        messages.append(Message("/tf", msgtype, stamp + 1_000_000, builder.tf_message([moving], msgtype)))
    return messages


# --- message topics ----------------------------------------------------------------------------


@pytest.mark.parametrize("container", list(Container))
def test_pose_stamped_track_from_every_container(tmp_path: Path, container: Container) -> None:
    path = write_sweep(tmp_path, container)
    sweep = make_sweep(N_POSES)
    with open_recording(path) as recording:
        (candidate,) = find_pose_candidates(recording)
        track = read_pose_track(recording, candidate)
    assert (candidate.topic, candidate.msgtype, candidate.field_path) == ("/pose", POSE_STAMPED, "pose")
    assert (candidate.kind, candidate.count, candidate.moving) == (PoseKind.MESSAGE, N_POSES, True)
    assert candidate.rate_hz == pytest.approx(100.0, rel=1e-3)
    assert candidate.parent_frame == track.frame_id == "iiwa_link_0"
    np.testing.assert_array_equal(track.timestamp_ns, sweep.stamp_ns)
    np.testing.assert_array_equal(track.log_time_ns, sweep.stamp_ns + 2_000_000)
    np.testing.assert_allclose(track.position_mm, sweep.position_m * 1000.0)
    np.testing.assert_allclose(track.orientation_xyzw, sweep.orientation_xyzw)
    assert track.notes == ()


@pytest.mark.parametrize(
    ("container", "msgtype", "field_path", "child_frame"),
    [
        (Container.BAG, CARTESIAN_POSE, "pose.pose", ""),
        (Container.ROSBAG2_SQLITE3, CARTESIAN_POSE, "pose.pose", ""),
        (Container.MCAP_ROS1, CARTESIAN_POSE, "pose.pose", ""),
        (Container.MCAP_ROS2, CARTESIAN_POSE, "pose.pose", ""),
        (Container.ROSBAG2_MCAP, "geometry_msgs/msg/TransformStamped", "transform", "probe"),
        (Container.BAG_LZ4, "nav_msgs/msg/Odometry", "pose.pose", "base_link"),
        (Container.MCAP_ROS2, "nav_msgs/msg/Odometry", "pose.pose", "base_link"),
    ],
)
def test_pose_fields_are_found_in_any_message_type(
    tmp_path: Path, container: Container, msgtype: str, field_path: str, child_frame: str
) -> None:
    topic = "/iiwa/state/CartesianPose"
    track = read_track(write_sweep(tmp_path, container, msgtype, topic))
    sweep = make_sweep(N_POSES)
    assert (track.source.topic, track.source.msgtype, track.source.field_path) == (topic, msgtype, field_path)
    assert track.source.child_frame == child_frame
    np.testing.assert_array_equal(track.timestamp_ns, sweep.stamp_ns)
    np.testing.assert_allclose(track.position_mm, sweep.position_m * 1000.0)


def write_custom_type_bag_without_its_definition(folder: Path, *, keep_others: bool) -> Path:
    """rosbag2 sqlite3: CartesianPose on /iiwa/state/CartesianPose with its definition removed, beside a
    motionless PoseStamped marker whose definition stays (``keep_others``) or goes too."""
    builder = Builder(ros1=False)
    messages = sweep_messages(
        builder, make_sweep(N_POSES), topic="/iiwa/state/CartesianPose", msgtype=CARTESIAN_POSE
    )
    marker = builder.pose_stamped(START_NS, (0.3, 0.1, 0.0), (0.0, 0.0, 0.0, 1.0), "iiwa_link_0")
    messages.insert(0, Message("/marker", POSE_STAMPED, START_NS, marker))
    path = write_recording(folder, "custom", Container.ROSBAG2_SQLITE3, messages)
    drop_definitions(path / f"{path.name}.db3", [CARTESIAN_POSE] if keep_others else None)
    return path


@pytest.mark.parametrize("keep_others", [True, False], ids=["other-definitions-kept", "no-definitions"])
def test_a_custom_type_without_a_stored_definition_is_read_from_msg_text(
    tmp_path: Path, keep_others: bool
) -> None:
    path = write_custom_type_bag_without_its_definition(tmp_path, keep_others=keep_others)
    with open_recording(path) as recording:
        assert [c.topic for c in find_pose_candidates(recording)] == ["/marker"]
        assert recording.undefined_topics() == {"/iiwa/state/CartesianPose": CARTESIAN_POSE}
    # The session names the nested type relative to its package, as iiwa_stack's .msg file does.
    types = parse_message_types(list(IIWA_MSGS.items()), tmp_path / "session.yaml")
    with open_recording(path, types) as recording:
        candidates = find_pose_candidates(recording)
        assert [c.topic for c in candidates] == ["/iiwa/state/CartesianPose", "/marker"]
        track = read_pose_track(recording, candidates[0])
        message = next(m for _, _, m in recording.messages(["/iiwa/state/CartesianPose"]))
    assert message.redundancy.turn == 89
    assert track.source.field_path == "pose.pose"
    np.testing.assert_allclose(track.position_mm, make_sweep(N_POSES).position_m * 1000.0)


def test_msg_text_naming_an_undefined_type_or_not_parsing_is_a_config_error(tmp_path: Path) -> None:
    path = write_custom_type_bag_without_its_definition(tmp_path, keep_others=True)
    session = tmp_path / "session.yaml"
    only_outer = parse_message_types([(CARTESIAN_POSE, IIWA_MSGS[CARTESIAN_POSE])], session)
    with pytest.raises(
        ConfigError,
        match="field 'redundancy' of iiwa_msgs/msg/CartesianPose is of type "
        "'iiwa_msgs/msg/RedundancyInformation', which neither message_types",
    ):
        open_recording(path, only_outer)
    with pytest.raises(
        ConfigError,
        match=r"The \.msg text of 'iiwa_msgs/msg/CartesianPose' under 'message_types' "
        r"in '.*session\.yaml' does not parse",
    ):
        parse_message_types([(CARTESIAN_POSE, "geometry_msgs/PoseStamped[ pose\n")], session)


def test_bare_pose_has_no_header_so_log_times_are_used(tmp_path: Path) -> None:
    track = read_track(write_sweep(tmp_path, Container.ROSBAG2_SQLITE3, "geometry_msgs/msg/Pose"))
    assert track.source.field_path == ""
    np.testing.assert_array_equal(track.timestamp_ns, make_sweep(N_POSES).stamp_ns + 2_000_000)
    assert track.notes == ("/pose: messages have no header; log times are used as time",)


def test_quaternions_are_normalised(tmp_path: Path) -> None:
    sweep = make_sweep(N_POSES)
    scaled = replace(sweep, orientation_xyzw=sweep.orientation_xyzw * 3.0)
    track = read_track(write_sweep(tmp_path, Container.BAG, sweep=scaled))
    np.testing.assert_allclose(np.linalg.norm(track.orientation_xyzw, axis=1), 1.0)
    np.testing.assert_allclose(track.orientation_xyzw, sweep.orientation_xyzw)


# --- TF chains ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("container", "msgtype"),
    [
        (Container.BAG, TF_MSGTYPE),
        (Container.BAG_BZ2, LEGACY_TF_MSGTYPE),
        (Container.ROSBAG2_SQLITE3, TF_MSGTYPE),
        (Container.MCAP_ROS1, TF_MSGTYPE),
        (Container.MCAP_ROS2, TF_MSGTYPE),
    ],
)
def test_tf_chain_composes_moving_and_static_edges(
    tmp_path: Path, container: Container, msgtype: str
) -> None:
    sweep = make_sweep(N_POSES)
    path = write_messages(
        tmp_path, "tf", container, tf_messages(Builder(ros1=container.ros1), sweep, msgtype)
    )
    with open_recording(path) as recording:
        candidates = find_pose_candidates(recording)
        assert [c.label for c in candidates] == ["/tf base->flange", "/tf base->camera", "/tf base->probe"]
        assert all(c.moving and c.count == N_POSES and c.kind == PoseKind.TF for c in candidates)
        assert all(c.msgtype == msgtype for c in candidates)
        chosen = select_pose_candidate(candidates, topic=None, frames=("/base", "probe"), path=path)
        track = read_pose_track(recording, chosen)
    expected_position = sweep.position_m + rotate(sweep.orientation_xyzw, np.array(STATIC_OFFSET_M))
    np.testing.assert_allclose(track.position_mm, expected_position * 1000.0, atol=1e-9)
    assert_same_rotation(track.orientation_xyzw, hamilton(sweep.orientation_xyzw, np.array(STATIC_ROTATION)))
    np.testing.assert_array_equal(track.timestamp_ns, sweep.stamp_ns)
    assert (track.frame_id, track.source.child_frame) == ("base", "probe")


def test_tf_edges_at_different_rates_are_interpolated_onto_the_fastest(tmp_path: Path) -> None:
    builder = Builder(ros1=False)
    fast = make_sweep(201, rate_hz=100.0)  # 0 .. 2 s, turning about z
    messages = []
    for stamp, orientation in zip(fast.stamp_ns.tolist(), fast.orientation_xyzw.tolist(), strict=True):
        edge = builder.transform_stamped(stamp, "base", "link1", (0.0, 0.0, 0.0), orientation)
        messages.append(Message("/tf", TF_MSGTYPE, stamp, builder.tf_message([edge])))
    slow_s = np.arange(0.5, 1.5001, 0.02)  # 50 Hz from 0.5 s to 1.5 s, x growing linearly
    for t_s in slow_s.tolist():
        stamp = START_NS + round(t_s * NS_PER_S)
        edge = builder.transform_stamped(stamp, "link1", "flange", (0.2 + 0.1 * t_s, 0.0, 0.0), (0, 0, 0, 1))
        messages.append(Message("/tf", TF_MSGTYPE, stamp + 1, builder.tf_message([edge])))
    path = write_messages(tmp_path, "rates", Container.ROSBAG2_SQLITE3, messages)
    track = read_track(path, "/tf", ("base", "flange"))
    inside = (fast.stamp_ns >= START_NS + NS_PER_S // 2) & (fast.stamp_ns <= START_NS + 3 * NS_PER_S // 2)
    assert len(track) == np.count_nonzero(inside) == 101
    np.testing.assert_array_equal(track.timestamp_ns, fast.stamp_ns[inside])
    t_s = (fast.stamp_ns[inside] - START_NS) / NS_PER_S
    expected = rotate(fast.orientation_xyzw[inside], np.column_stack([0.2 + 0.1 * t_s, 0 * t_s, 0 * t_s]))
    np.testing.assert_allclose(track.position_mm, expected * 1000.0, atol=1e-6)
    assert any("dropped 100 poses outside the time range" in note for note in track.notes)


def test_static_transforms_alone_are_no_candidates(tmp_path: Path) -> None:
    builder = Builder(ros1=False)
    statics = tf_messages(builder, make_sweep(2))[:1]
    path = write_messages(tmp_path, "static", Container.ROSBAG2_SQLITE3, statics)
    with open_recording(path) as recording:
        candidates = find_pose_candidates(recording)
    assert candidates == []
    with pytest.raises(RecordingError, match=r"'.*static' holds no pose stream"):
        select_pose_candidate(candidates, topic=None, frames=None, path=path)


def test_a_recording_where_nothing_moves_is_an_error(tmp_path: Path) -> None:
    sweep = make_sweep(N_POSES)
    parked = replace(
        sweep,
        position_m=np.full_like(sweep.position_m, 0.4),
        orientation_xyzw=sweep.orientation_xyzw[:1] * np.ones((N_POSES, 1)),
    )
    messages = sweep_messages(Builder(ros1=True), parked) + tf_messages(Builder(ros1=True), make_sweep(1))[:1]
    path = write_messages(tmp_path, "parked", Container.BAG, messages)
    with pytest.raises(
        RecordingError, match=r"No pose stream moves in '.*parked.bag'.*\[/pose \(300 @ 100.0 Hz\)\]"
    ):
        read_track(path)


# --- invalid values and stamps -----------------------------------------------------------------


@pytest.mark.parametrize(
    ("column", "value", "index"),
    [("orientation_xyzw", 0.0, 7), ("orientation_xyzw", np.nan, 11), ("position_m", np.nan, 3)],
)
def test_invalid_poses_are_errors_that_name_the_message(
    tmp_path: Path, column: str, value: float, index: int
) -> None:
    sweep = make_sweep(N_POSES)
    broken = getattr(sweep, column).copy()
    broken[index] = value
    path = write_sweep(tmp_path, Container.ROSBAG2_MCAP, sweep=replace(sweep, **{column: broken}))
    stamp = sweep.stamp_ns[index]
    with pytest.raises(
        RecordingError,
        match=rf"Invalid poses on '/pose' in '.*rosbag2_mcap': 1 messages .* "
        rf"message #{index} \(stamp {stamp} ns\)",
    ):
        read_track(path)


def test_repeated_stamps_are_dropped_and_counted(tmp_path: Path) -> None:
    sweep = make_sweep(N_POSES)
    messages = sweep_messages(Builder(ros1=False), sweep)
    copies = [replace(messages[i], log_time_ns=messages[i].log_time_ns + 1) for i in (10, 20)]
    other = sweep_messages(Builder(ros1=False), replace(sweep, position_m=sweep.position_m + 0.01))[30]
    path = write_messages(
        tmp_path,
        "dup",
        Container.ROSBAG2_SQLITE3,
        [*messages, *copies, replace(other, log_time_ns=other.log_time_ns + 1)],
    )
    track = read_track(path)
    assert len(track) == N_POSES
    np.testing.assert_allclose(track.position_mm, sweep.position_m * 1000.0)
    assert track.notes == (
        "/pose: dropped 3 messages with a repeated header stamp (1 with another pose; the first was kept)",
    )


def test_rare_out_of_order_stamps_are_sorted(tmp_path: Path) -> None:
    sweep = make_sweep(N_POSES)
    messages = sweep_messages(Builder(ros1=True), sweep)
    for i in (50, 200):  # swap the payloads, keep the log times in order
        messages[i], messages[i + 1] = (
            replace(messages[i], data=messages[i + 1].data),
            replace(messages[i + 1], data=messages[i].data),
        )
    track = read_track(write_messages(tmp_path, "swapped", Container.BAG, messages))
    np.testing.assert_array_equal(track.timestamp_ns, sweep.stamp_ns)
    np.testing.assert_allclose(track.position_mm, sweep.position_m * 1000.0)
    assert track.notes == ("/pose: 2 header stamps went backwards; the poses were sorted by stamp",)


def test_many_stamps_going_backwards_is_an_error(tmp_path: Path) -> None:
    sweep = make_sweep(N_POSES)
    shuffled = replace(sweep, stamp_ns=np.random.default_rng(0).permutation(sweep.stamp_ns))
    messages = sweep_messages(Builder(ros1=True), shuffled)
    logged = [replace(m, log_time_ns=int(t)) for m, t in zip(messages, sweep.stamp_ns, strict=True)]
    path = write_messages(tmp_path, "shuffled", Container.BAG, logged)
    with pytest.raises(
        RecordingError,
        match=r"Header stamps on '/pose' in '.*shuffled.bag' go backwards \d+ times in 300 messages",
    ):
        read_track(path)


def test_zero_stamps_fall_back_to_log_times(tmp_path: Path) -> None:
    sweep = make_sweep(N_POSES)
    messages = sweep_messages(Builder(ros1=False), replace(sweep, stamp_ns=np.zeros(N_POSES, dtype=np.int64)))
    logged = [replace(m, log_time_ns=int(t)) for m, t in zip(messages, sweep.stamp_ns, strict=True)]
    track = read_track(write_messages(tmp_path, "zero", Container.MCAP_ROS2, logged))
    np.testing.assert_array_equal(track.timestamp_ns, sweep.stamp_ns)
    assert track.notes == ("/pose: every header stamp is 0; log times are used as time",)


def test_stamps_on_another_clock_are_noted(tmp_path: Path) -> None:
    sweep = make_sweep(N_POSES)
    sim = replace(sweep, stamp_ns=sweep.stamp_ns - START_NS + 930 * NS_PER_S)
    messages = [
        replace(m, log_time_ns=int(t))
        for m, t in zip(sweep_messages(Builder(ros1=False), sim), sweep.stamp_ns, strict=True)
    ]
    track = read_track(write_messages(tmp_path, "sim", Container.ROSBAG2_SQLITE3, messages))
    np.testing.assert_array_equal(track.timestamp_ns, sim.stamp_ns)
    offset_s = (START_NS - 930 * NS_PER_S) / NS_PER_S
    assert track.notes == (
        f"/pose: header stamps are {offset_s:.3f} s behind the log times (median; simulation time or an "
        "unsynchronised clock?); the header stamps are used as time",
    )


def test_truncated_mcap_gives_the_recovered_poses_and_says_so(tmp_path: Path) -> None:
    messages = sweep_messages(Builder(ros1=False), make_sweep(3000))
    full = write_recording(tmp_path, "full", Container.MCAP_ROS2, messages, chunk_size_bytes=16 * 1024)
    track = read_track(truncate_copy(full, tmp_path / "cut.mcap", 0.6))
    assert 1000 < len(track) < 3000
    assert any(f"recovered {len(track)} messages" in note for note in track.notes)


# --- selection ---------------------------------------------------------------------------------


def candidate(topic: str, moving: bool = True, frames: tuple[str, str] | None = None) -> PoseCandidate:
    kind = PoseKind.TF if frames else PoseKind.MESSAGE
    parent, child = frames or ("", "")
    return PoseCandidate(topic, POSE_STAMPED, kind, 100, 10.0, moving, parent, child)


def test_select_the_one_moving_candidate() -> None:
    chosen = candidate("/probe")
    assert (
        select_pose_candidate(
            [candidate("/parked", False), chosen], topic=None, frames=None, path=Path("s.bag")
        )
        is chosen
    )


def test_select_with_several_moving_candidates_lists_them() -> None:
    candidates = [candidate("/a"), candidate("/tf", frames=("base", "tool")), candidate("/parked", False)]
    with pytest.raises(
        RecordingError,
        match=r"Several pose streams move in 's\.bag': \[/a \(100 @ 10\.0 Hz\), "
        r"/tf base->tool \(100 @ 10\.0 Hz\)\]\. "
        r"Pass --pose-topic TOPIC \(and --pose-frames PARENT,CHILD for a TF chain\)",
    ):
        select_pose_candidate(candidates, topic=None, frames=None, path=Path("s.bag"))
    assert select_pose_candidate(candidates, topic="/a", frames=None, path=Path("s.bag")) is candidates[0]
    assert (
        select_pose_candidate(candidates, topic=None, frames=("base", "tool"), path=Path("s.bag"))
        is candidates[1]
    )


def test_select_names_what_exists_when_the_named_one_does_not() -> None:
    candidates = [candidate("/b"), candidate("/a"), candidate("/tf", frames=("base", "tool"))]
    with pytest.raises(
        RecordingError, match=r"Pose topic '/nope' not found in 's\.bag'; pose topics: \['/a', '/b', '/tf'\]"
    ):
        select_pose_candidate(candidates, topic="/nope", frames=None, path=Path("s.bag"))
    with pytest.raises(
        RecordingError,
        match=r"TF chain base->probe not found in 's\.bag'; chains: \[/tf base->tool .*--pose-frames",
    ):
        select_pose_candidate(candidates, topic="/tf", frames=("base", "probe"), path=Path("s.bag"))


def test_select_refuses_a_named_candidate_that_does_not_move() -> None:
    with pytest.raises(RecordingError, match=r"No pose stream moves .*\[/parked \(100 @ 10\.0 Hz\)\]"):
        select_pose_candidate(
            [candidate("/parked", False), candidate("/a")], topic="/parked", frames=None, path=Path("s.bag")
        )


def test_select_lists_at_most_twenty_labels() -> None:
    candidates = [candidate(f"/p{i:02d}") for i in range(25)]
    with pytest.raises(RecordingError, match=r"/p19 \(100 @ 10\.0 Hz\)\] and 5 more\."):
        select_pose_candidate(candidates, topic=None, frames=None, path=Path("s.bag"))


# --- real recordings by other projects ---------------------------------------------------------


@pytest.mark.realdata
@pytest.mark.skipif(not DATA.exists(), reason="../shared/data is absent")
def test_real_tf_examples_give_identical_chains_from_ros1_and_rosbag2() -> None:
    results = []
    for path in (DATA / "ros1" / "evo_tf_example.bag", DATA / "ros2" / "evo_tf_example"):
        with open_recording(path) as recording:
            candidates = find_pose_candidates(recording)
            tracks = [read_pose_track(recording, c) for c in candidates]
        results.append((candidates, tracks))
    (candidates, tracks), (candidates2, tracks2) = results
    assert [(c.label, c.count, c.moving) for c in candidates] == [
        ("/tf odom->base_footprint", 517, True),
        ("/tf odom->base_link", 517, True),
    ]
    assert candidates == candidates2
    for track, track2 in zip(tracks, tracks2, strict=True):
        assert len(track) == 517
        np.testing.assert_array_equal(track.timestamp_ns, track2.timestamp_ns)
        np.testing.assert_array_equal(track.position_mm, track2.position_mm)
        np.testing.assert_array_equal(track.orientation_xyzw, track2.orientation_xyzw)
    assert tracks[1].frame_id == "odom"


@pytest.mark.realdata
@pytest.mark.skipif(not DATA.exists(), reason="../shared/data is absent")
def test_real_nav2_mcap_candidates_selection_and_sim_time_note() -> None:
    path = DATA / "ros2" / "evo_nav2_turtlebot.mcap"
    with open_recording(path) as recording:
        candidates = find_pose_candidates(recording)
        by_label = {c.label: c for c in candidates}
        odom, amcl = by_label["/odom"], by_label["/amcl_pose"]
        assert (odom.msgtype, odom.count, odom.field_path, odom.moving) == (
            "nav_msgs/msg/Odometry",
            2639,
            "pose.pose",
            True,
        )
        assert (amcl.msgtype, amcl.count, amcl.field_path) == (
            "geometry_msgs/msg/PoseWithCovarianceStamped",
            135,
            "pose.pose",
        )
        assert {"/tf map->odom", "/tf odom->base_link", "/tf map->base_link"} <= by_label.keys()
        assert "/tf base_link->base_footprint" not in by_label  # static only
        with pytest.raises(
            RecordingError,
            match=r"Several pose streams move in '.*nav2_turtlebot.mcap': \[/amcl_pose .*/odom",
        ):
            select_pose_candidate(candidates, topic=None, frames=None, path=path)
        track = read_pose_track(
            recording, select_pose_candidate(candidates, topic="/odom", frames=None, path=path)
        )
    assert len(track) == 2639
    assert 900 * NS_PER_S < track.timestamp_ns[0] < 1000 * NS_PER_S
    assert np.all(np.diff(track.timestamp_ns) > 0)
    assert any("behind the log times" in note and "simulation time" in note for note in track.notes)


@pytest.mark.slow
@pytest.mark.parametrize("container", [Container.BAG, Container.ROSBAG2_SQLITE3, Container.MCAP_ROS2])
def test_100k_poses_read_in_well_under_3_s(tmp_path: Path, container: Container) -> None:
    path = write_sweep(tmp_path, container, sweep=make_sweep(100_000))
    with open_recording(path) as recording:
        (chosen,) = find_pose_candidates(recording)
        start = time.perf_counter()
        track = read_pose_track(recording, chosen)
        elapsed_s = time.perf_counter() - start
    assert len(track) == 100_000
    assert elapsed_s < 3.0
