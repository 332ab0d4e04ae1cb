"""Ingest of recordings written by independent code with other labs' conventions, checked against truth.

Nothing here uses ``sacrum_data.synth``: a small trajectory generator of its own plans 11 parallel sweeps
(pauses at both ends, the probe lifted and carried to the next start), renders screen captures whose
ultrasound image is a function of the probe position, and the real writers store them as five labs
would: a ROS 1 bag with the iiwa_stack pose type beside an OpenCV video and its timestamp sidecar; a
rosbag2 MCAP with a TF tree (a base whose "up" is +y) and JPEG image messages; a bare zstd MCAP beside
a variable-rate H.264 Matroska video timed by session.yaml; a rosbag2 sqlite3 bag with odometry and a
static marker beside a PNG sequence; a rosbag2 sqlite3 bag without message definitions, the custom pose
type's .msg text in session.yaml. One ingest run takes them all; every stored frame is checked
against the bin and position the generator says it was taken at.
"""

from __future__ import annotations

import csv
from collections.abc import Callable
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

import av
import cv2
import numpy as np
import numpy.typing as npt
import pandas as pd
import pytest
from scipy.spatial.transform import Rotation
from typer.testing import CliRunner

from sacrum_data.cli import app
from sacrum_data.dataset import open_dataset
from tests.unit.sources.bagfactory import (
    CARTESIAN_POSE,
    START_NS,
    Builder,
    Container,
    Message,
    drop_definitions,
    sweep_messages,
    write_recording,
)
from tests.unit.sources.bagfactory import Sweep as PoseSamples

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

ROWS, COLS, K = 11, 15, 5
STORED_HW = (40, 48)
NS_PER_S = 1_000_000_000
RAMP_S = 0.15
"""Acceleration time of every robot move (trapezoidal speed profile)."""
LIFT_SPEED_MM_S = 60.0
TRANSIT_SPEED_MM_S = 150.0
BUMP_MM = 4.0
"""The skin bulges this much at the middle of each sweep: bins are equal lengths of the curved path."""
SCREEN_HW = (120, 160)
US_BOX = (20, 12, 120, 100)
"""The ultrasound image on the screen capture: x, y, width, height."""
US_EDGES = np.array([US_BOX[0], US_BOX[1], US_BOX[0] + US_BOX[2], US_BOX[1] + US_BOX[3]])
PX_PER_MM = 2.0
TEXTURE = cv2.GaussianBlur(np.random.default_rng(1234).uniform(0, 255, (180, 420)), (0, 0), 1.5)
TEXTURE = np.clip((TEXTURE - TEXTURE.mean()) * 4.0 + 128.0, 20, 235)
"""Tissue: the image window slides over it with the probe (along: columns, lateral: rows)."""


# --- the scan: a protocol, its moves, the probe pose and the bin at any time -------------------------


@dataclass(frozen=True)
class Protocol:
    """How one lab's robot scans: 11 sweeps side by side; canonical coordinates along, lateral, lift (mm)."""

    speed_mm_s: float = 30.0
    length_mm: float = 120.0
    spacing_mm: float = 20.0
    pause_s: float = 0.5
    lift_mm: float = 25.0
    serpentine: bool = False


@dataclass(frozen=True)
class Move:
    """One robot move between two canonical states (along, lateral, lift), trapezoidal in time."""

    t0_s: float
    t1_s: float
    start: tuple[float, float, float]
    end: tuple[float, float, float]


def plan_moves(protocol: Protocol) -> tuple[list[Move], float]:
    """The moves of a scan (descend, sweep, pause, lift, carry, descend, ...) and its duration in s."""
    moves: list[Move] = []
    t, state = 0.5, (0.0, 0.0, protocol.lift_mm)

    def go(target: tuple[float, float, float], speed_mm_s: float, pause_s: float = 0.0) -> None:
        nonlocal t, state
        distance = float(np.linalg.norm(np.subtract(target, state)))
        duration = distance / speed_mm_s + RAMP_S
        moves.append(Move(t, t + duration, state, target))
        t, state = t + duration + pause_s, target

    length, lift = protocol.length_mm, protocol.lift_mm
    for row in range(ROWS):
        lateral = row * protocol.spacing_mm
        start = length if protocol.serpentine and row % 2 else 0.0
        if row:
            go((start, lateral, lift), TRANSIT_SPEED_MM_S)
        go((start, lateral, 0.0), LIFT_SPEED_MM_S, protocol.pause_s)
        go((length - start, lateral, 0.0), protocol.speed_mm_s, protocol.pause_s)
        go((length - start, lateral, lift), LIFT_SPEED_MM_S)
    return moves, t + 0.5


def _progress(tau: FloatArray, duration: float) -> FloatArray:
    """Fraction of a move done after `tau` s of `duration`: constant speed between two ramps."""
    ramp = min(RAMP_S, duration / 3)
    cruise = 1.0 / (duration - ramp)
    accel = cruise / ramp
    tail = 1.0 - 0.5 * accel * (duration - tau) ** 2
    out: FloatArray = np.where(
        tau < ramp, 0.5 * accel * tau**2, np.where(tau > duration - ramp, tail, cruise * (tau - ramp / 2))
    )
    return out


def canonical_state(moves: list[Move], t_s: FloatArray) -> FloatArray:
    """(N, 3) along, lateral, lift in mm at times `t_s` (N,): a move's path, or held between moves."""
    state = np.tile(np.asarray(moves[0].start, dtype=np.float64), (len(t_s), 1))
    for move in moves:
        after = t_s >= move.t0_s
        state[after] = move.end
        inside = after & (t_s < move.t1_s)
        done = _progress(t_s[inside] - move.t0_s, move.t1_s - move.t0_s)[:, None]
        state[inside] = np.asarray(move.start) + done * np.subtract(move.end, move.start)
    return state


def skin_mm(along: FloatArray, protocol: Protocol) -> FloatArray:
    """Height of the skin above the sweep plane along each sweep."""
    out: FloatArray = BUMP_MM * np.sin(np.pi * along / protocol.length_mm)
    return out


def true_bins(state: FloatArray, protocol: Protocol) -> tuple[IntArray, IntArray]:
    """Row (sweep in acquisition order) and column of probe states on the skin; -1 where lifted.

    Column 0 is the end where the first sweep started; columns are equal arc lengths of the path.
    """
    along, lateral, lift = state.T
    row = np.rint(lateral / protocol.spacing_mm).astype(np.int64)
    on_line = (lift < 0.5) & (np.abs(lateral - row * protocol.spacing_mm) < 0.5)
    grid = np.linspace(0.0, protocol.length_mm, 2001)
    slope = np.gradient(skin_mm(grid, protocol), grid)
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(1.0, slope[1:]) * np.diff(grid))])
    col = np.clip(np.floor(COLS * np.interp(along, grid, arc) / arc[-1]), 0, COLS - 1).astype(np.int64)
    return np.where(on_line, row, -1), np.where(on_line, col, -1)


@dataclass(frozen=True)
class Frame:
    """How a base frame lies against the scan: its axes as columns (along, lateral, up) and an origin."""

    axes: FloatArray
    origin_mm: tuple[float, float, float]

    def pose(self, state: FloatArray, protocol: Protocol) -> tuple[FloatArray, FloatArray]:
        """Probe positions (N, 3) in mm and orientations (N, 4) xyzw, in this base frame."""
        along, lateral, lift = state.T
        canonical = np.column_stack([along, lateral, skin_mm(along, protocol) + lift])
        position = np.asarray(self.origin_mm) + canonical @ self.axes.T
        tilt = np.deg2rad(6.0) * np.sin(2 * np.pi * along / protocol.length_mm)
        rotation = (
            Rotation.from_matrix(self.axes)
            * Rotation.from_rotvec(tilt[:, None] * np.array([0.0, 1.0, 0.0]))
            * Rotation.from_euler("x", 180.0, degrees=True)
        )
        quat: FloatArray = rotation.as_quat()
        return position, quat


Z_UP = Frame(np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]), (550.0, -60.0, 180.0))
"""iiwa_link_0 (REP 103, z up): sweeps along +y, lateral along -x."""
Y_UP = Frame(np.array([[-1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]]), (620.0, 240.0, -90.0))
"""A base with "up" along +y: sweeps along -x, lateral along +z."""
TILTED = Frame(
    (Rotation.from_euler("z", 30.0, degrees=True) * Rotation.from_euler("x", 12.0, degrees=True)).as_matrix(),
    (400.0, -150.0, 250.0),
)
"""z up, but the patient lies turned by 30 degrees and tilted by 12 degrees about the sweeps."""


def render(state: FloatArray) -> list[npt.NDArray[np.uint8]]:
    """Gray screen captures (H, W) for probe states (N, 3): tissue under the probe in a static interface."""
    x, y, w, h = US_BOX
    screen = np.full(SCREEN_HW, 28, dtype=np.uint8)
    screen[2:8, 4:60] = 200  # patient name
    screen[y : y + h, x + w + 6 : x + w + 10] = np.linspace(0, 255, h, dtype=np.uint8)[:, None]  # gray bar
    reverb = np.zeros((h, w))
    reverb[5::18] = 90.0
    frames = []
    for along, lateral, lift in state:
        c0, r0 = round(along * PX_PER_MM), round(lateral * 0.3)
        contact = float(np.clip(1.0 - lift / 2.0, 0.0, 1.0))
        image = contact * TEXTURE[r0 : r0 + h, c0 : c0 + w] + (1.0 - contact) * reverb
        frame = screen.copy()
        frame[y : y + h, x : x + w] = np.rint(image).astype(np.uint8)
        frames.append(frame)
    return frames


# --- the recordings, written by each lab's own tools -------------------------------------------------


@dataclass(frozen=True)
class Truth:
    """What a subject really was: its protocol, its base frame and the capture time of every frame."""

    protocol: Protocol
    frame: Frame
    moves: list[Move]
    frame_time_s: FloatArray
    """(N,) robot-clock time of frame i, in s from START_NS."""


def _poses(protocol: Protocol, frame: Frame, rate_hz: float, seed: int) -> tuple[list[Move], PoseSamples]:
    moves, duration = plan_moves(protocol)
    jitter = np.random.default_rng(seed).uniform(-3e-4, 3e-4, int(duration * rate_hz))
    t_s = np.arange(len(jitter)) / rate_hz + jitter
    position_mm, quat = frame.pose(canonical_state(moves, t_s), protocol)
    return moves, PoseSamples(_ns(t_s), position_mm / 1000.0, quat)


def _frame_times(moves: list[Move], fps: float, seed: int, *, drops: int = 0) -> FloatArray:
    """Grabber times: nominal rate with jitter (and dropped frames), from before the scan to its end."""
    rng = np.random.default_rng(seed)
    end = moves[-1].t1_s + 0.3
    t_s = np.arange(-0.3, end, 1.0 / fps) + rng.uniform(-0.003, 0.003, int(np.ceil((end + 0.3) * fps)))
    dropped = rng.choice(np.arange(10, len(t_s) - 10), size=drops, replace=False)
    return np.delete(t_s, dropped)


def _ns(t_s: FloatArray) -> IntArray:
    return START_NS + np.rint(t_s * NS_PER_S).astype(np.int64)


def _bgr(gray: npt.NDArray[np.uint8]) -> npt.NDArray[np.uint8]:
    return np.ascontiguousarray(np.repeat(gray[:, :, None], 3, axis=2))


def write_iiwa_bag_and_opencv_video(folder: Path) -> Truth:
    """ROS 1 bag (LZ4) with iiwa_msgs/CartesianPose at 200 Hz; mp4v video by OpenCV at 30 fps + sidecar."""
    protocol = Protocol(speed_mm_s=30.0)
    moves, samples = _poses(protocol, Z_UP, 200.0, seed=1)
    messages = sweep_messages(
        Builder(ros1=True), samples, topic="/iiwa/state/CartesianPose", msgtype=CARTESIAN_POSE
    )
    write_recording(folder, "iiwa_2023-03-14-10-02-11", Container.BAG_LZ4, messages)
    frame_time_s = _frame_times(moves, 30.0, seed=2)
    _write_opencv_video_with_sidecar(folder / "grabber.mp4", moves, frame_time_s, 30.0)
    return Truth(protocol, Z_UP, moves, frame_time_s)


def _write_opencv_video_with_sidecar(
    video: Path, moves: list[Move], frame_time_s: FloatArray, fps: float
) -> None:
    writer = cv2.VideoWriter(
        str(video), cv2.CAP_FFMPEG, cv2.VideoWriter.fourcc(*"mp4v"), fps, SCREEN_HW[::-1]
    )
    assert writer.isOpened()
    for gray in render(canonical_state(moves, frame_time_s)):
        writer.write(_bgr(gray))
    writer.release()
    with video.with_suffix(".timestamps.csv").open("w", newline="") as f:
        rows = csv.writer(f)
        rows.writerow(["frame_index", "timestamp_ns"])
        rows.writerows(enumerate(_ns(frame_time_s).tolist()))


def write_iiwa_db3_without_definitions(folder: Path) -> Truth:
    """rosbag2 sqlite3 as recorded before ROS 2 Iron, without message definitions: iiwa_msgs/CartesianPose at
    100 Hz, its .msg text (and that of the type it nests) in session.yaml; mp4v video at 25 fps + sidecar."""
    protocol = Protocol(speed_mm_s=25.0)
    moves, samples = _poses(protocol, Z_UP, 100.0, seed=11)
    messages = sweep_messages(
        Builder(ros1=False), samples, topic="/iiwa/state/CartesianPose", msgtype=CARTESIAN_POSE
    )
    bag = write_recording(folder, "iiwa_humble", Container.ROSBAG2_SQLITE3, messages)
    drop_definitions(bag / f"{bag.name}.db3")
    (folder / "session.yaml").write_text(
        "message_types:\n"
        "  iiwa_msgs/CartesianPose: |\n"
        "    geometry_msgs/PoseStamped pose\n"
        "    RedundancyInformation redundancy\n"
        "  iiwa_msgs/RedundancyInformation: |\n"
        "    float64 e1\n"
        "    int32 status\n"
        "    int32 turn\n"
    )
    frame_time_s = _frame_times(moves, 25.0, seed=12)
    _write_opencv_video_with_sidecar(folder / "grabber.mp4", moves, frame_time_s, 25.0)
    return Truth(protocol, Z_UP, moves, frame_time_s)


FLANGE_TO_PROBE = Rotation.from_euler("z", 90.0, degrees=True), np.array([0.0, 0.02, 0.16])
"""The probe holder: pose of the probe in the flange frame (rotation, translation in m)."""
STATIC_STAMP_NS = START_NS - 256 * NS_PER_S
"""/tf_static was published long before the recording started, as a latched topic is."""


def _tf_messages(builder: Builder, probe: PoseSamples) -> list[Message]:
    """The TF tree of a robot holding the probe: world->base and flange->probe static, base->iiwa_link_4
    ->flange moving (both edges in one message per stamp, as robot_state_publisher sends them)."""
    holder, offset = FLANGE_TO_PROBE
    flange = Rotation.from_quat(probe.orientation_xyzw) * holder.inv()
    flange_m = probe.position_m - flange.apply(offset)
    elbow = Rotation.from_rotvec(0.5 * flange.as_rotvec())
    elbow_m = 0.5 * flange_m + (0.0, 0.3, 0.0)
    link_m = elbow.inv().apply(flange_m - elbow_m)
    link = (elbow.inv() * flange).as_quat()
    static = [
        builder.transform_stamped(
            STATIC_STAMP_NS, "world", "base", (1.2, 0.0, 0.8), (0, 0, 0.7071068, 0.7071068)
        ),
        builder.transform_stamped(STATIC_STAMP_NS, "flange", "probe", offset.tolist(), holder.as_quat()),
    ]
    messages = [Message("/tf_static", "tf2_msgs/msg/TFMessage", START_NS, builder.tf_message(static))]
    rows = zip(probe.stamp_ns.tolist(), elbow_m, elbow.as_quat(), link_m, link, strict=True)
    for stamp, elbow_at, elbow_quat, link_at, link_quat in rows:
        edges = [
            builder.transform_stamped(stamp, "base", "iiwa_link_4", elbow_at, elbow_quat),
            builder.transform_stamped(stamp, "iiwa_link_4", "flange", link_at, link_quat),
        ]
        messages.append(
            Message("/tf", "tf2_msgs/msg/TFMessage", stamp + 1_000_000, builder.tf_message(edges))
        )
    return messages


def write_tf_bag_with_jpeg_frames(folder: Path) -> Truth:
    """rosbag2 MCAP: a TF tree at 100 Hz whose base has "up" along +y, serpentine sweeps; JPEG
    CompressedImage messages at 25 fps on /us/image_compressed; session.yaml names the chain."""
    protocol = Protocol(speed_mm_s=25.0, serpentine=True)
    moves, probe = _poses(protocol, Y_UP, 100.0, seed=3)
    builder = Builder(ros1=False)
    messages = _tf_messages(builder, probe)
    frame_time_s = _frame_times(moves, 25.0, seed=4)
    image_type = builder.types["sensor_msgs/msg/CompressedImage"]
    stamps = _ns(frame_time_s).tolist()
    for stamp, gray in zip(stamps, render(canonical_state(moves, frame_time_s)), strict=True):
        data = cv2.imencode(".jpg", _bgr(gray), [cv2.IMWRITE_JPEG_QUALITY, 90])[1].reshape(-1)
        image = image_type(
            header=builder.header(stamp, "us_probe"), format="bgr8; jpeg compressed bgr8", data=data
        )
        messages.append(
            Message("/us/image_compressed", "sensor_msgs/msg/CompressedImage", stamp + 30_000_000, image)
        )
    messages.sort(key=lambda m: m.log_time_ns)
    write_recording(folder, "rosbag2_2024_05_02-10_11_12", Container.ROSBAG2_MCAP, messages)
    (folder / "session.yaml").write_text("pose_frames: [base, probe]\n")
    return Truth(protocol, Y_UP, moves, frame_time_s)


def write_mcap_and_h264_mkv(folder: Path) -> Truth:
    """Bare zstd MCAP by mcap_ros2 with PoseStamped at 125 Hz; H.264 Matroska by PyAV with the grabber's
    variable frame times and no sidecar; the video's start on the robot clock in session.yaml."""
    protocol = Protocol(speed_mm_s=30.0, length_mm=135.0)
    moves, samples = _poses(protocol, TILTED, 125.0, seed=5)
    messages = sweep_messages(Builder(ros1=False), samples, topic="/ur/tcp_pose", frame_id="base_link")
    write_recording(folder, "scan", Container.MCAP_ROS2, messages)
    frame_time_s = _frame_times(moves, 30.0, seed=6, drops=6)
    with av.open(str(folder / "screen.mkv"), mode="w") as container:
        stream = container.add_stream("libx264", rate=30, options={"crf": "16", "preset": "ultrafast"})
        stream.width, stream.height = SCREEN_HW[1], SCREEN_HW[0]
        stream.pix_fmt = "yuv420p"
        stream.codec_context.time_base = Fraction(1, 1000)
        origin = frame_time_s[0]
        for t, gray in zip(frame_time_s, render(canonical_state(moves, frame_time_s)), strict=True):
            frame = av.VideoFrame.from_ndarray(_bgr(gray), format="bgr24")
            frame.pts, frame.time_base = round((t - origin) * 1000), Fraction(1, 1000)
            container.mux(stream.encode(frame))
        container.mux(stream.encode(None))
    (folder / "session.yaml").write_text(f"video_start_ns: {int(_ns(frame_time_s[:1])[0])}\n")
    return Truth(protocol, TILTED, moves, frame_time_s)


MARKER_M = np.array([0.3, 0.1, 0.05])
"""A tracked marker on the phantom: it stays put (0.2 mm of tracking noise)."""


def write_odometry_db3_and_png_sequence(folder: Path) -> Truth:
    """rosbag2 sqlite3: nav_msgs/Odometry at 150 Hz and a motionless marker PoseStamped; colour PNGs at
    20 fps in frames/ with frames.csv on the robot clock."""
    protocol = Protocol(speed_mm_s=20.0)
    moves, samples = _poses(protocol, Z_UP, 150.0, seed=7)
    builder = Builder(ros1=False)
    messages = sweep_messages(
        builder, samples, topic="/odom", msgtype="nav_msgs/msg/Odometry", frame_id="odom"
    )
    marker = np.random.default_rng(8).normal(0.0, 2e-4, (len(samples.stamp_ns[::5]), 3)) + MARKER_M
    for stamp, position in zip(samples.stamp_ns[::5].tolist(), marker, strict=True):
        pose = builder.pose_stamped(stamp, position, (0.0, 0.0, 0.0, 1.0), "odom")
        messages.append(
            Message("/phantom/marker_pose", "geometry_msgs/msg/PoseStamped", stamp + 500_000, pose)
        )
    messages.sort(key=lambda m: m.log_time_ns)
    write_recording(folder, "odom_run", Container.ROSBAG2_SQLITE3, messages)
    frame_time_s = _frame_times(moves, 20.0, seed=9)
    pngs = folder / "frames"
    pngs.mkdir()
    with (pngs / "frames.csv").open("w", newline="") as f:
        rows = csv.writer(f)
        rows.writerow(["frame_index", "filename", "timestamp_ns"])
        for index, (stamp, gray) in enumerate(
            zip(_ns(frame_time_s).tolist(), render(canonical_state(moves, frame_time_s)), strict=True)
        ):
            colour = _bgr(gray)
            colour[2:8, 4:60] = (0, 200, 255)  # the interface text is yellow
            cv2.imwrite(str(pngs / f"us_{index:05d}.png"), colour)
            rows.writerow([index, f"us_{index:05d}.png", stamp])
    return Truth(protocol, Z_UP, moves, frame_time_s)


@dataclass(frozen=True)
class Variant:
    """A lab's way of recording a subject, and the clock alignment ingest must choose for it."""

    write: Callable[[Path], Truth]
    sync_method: str


VARIANTS = {
    "iiwa_ros1": Variant(write_iiwa_bag_and_opencv_video, "timestamps-csv"),
    "tf_yup_jpeg": Variant(write_tf_bag_with_jpeg_frames, "bag-frames"),
    "mcap_h264": Variant(write_mcap_and_h264_mkv, "session-video-start"),
    "odom_png": Variant(write_odometry_db3_and_png_sequence, "timestamps-csv"),
    "iiwa_db3": Variant(write_iiwa_db3_without_definitions, "timestamps-csv"),
}


@dataclass(frozen=True)
class Ingested:
    """The dataset of one ingest run over every variant, and each subject's truth."""

    grids: Path
    truths: dict[str, Truth]


@pytest.fixture(scope="module")
def ingested(tmp_path_factory: pytest.TempPathFactory) -> Ingested:
    """Every variant written as a subject folder of one raw folder, ingested once with two jobs."""
    raw = tmp_path_factory.mktemp("foreign") / "raw"
    truths = {}
    for sid, variant in VARIANTS.items():
        (raw / sid).mkdir(parents=True)
        truths[sid] = variant.write(raw / sid)
    grids = raw.parent / "grids"
    size = "x".join(map(str, STORED_HW))
    result = CliRunner().invoke(
        app, ["ingest", str(raw), "--out", str(grids), "--jobs", "2", "--frame-size", size, "--quiet"]
    )
    assert result.exit_code == 0, result.output
    return Ingested(grids, truths)


def _stored(ingested: Ingested, sid: str) -> tuple[pd.DataFrame, Truth, FloatArray]:
    frames = open_dataset(ingested.grids).frames
    stored = frames[frames.subject_id == sid]
    truth = ingested.truths[sid]
    return stored, truth, truth.frame_time_s[stored.source_frame_index.to_numpy()]


@pytest.mark.parametrize("sid", list(VARIANTS))
def test_grid_is_complete(ingested: Ingested, sid: str) -> None:
    ds = open_dataset(ingested.grids)
    stored = ds.frames[ds.frames.subject_id == sid]
    assert len(stored) == ROWS * COLS * K
    assert len(ds.bins[ds.bins.subject_id == sid]) == ROWS * COLS
    assert ds.load_frames(sid).shape == (ROWS, COLS, K, *STORED_HW)
    per_bin = stored.groupby(["row", "col"]).source_frame_index.nunique()
    assert (per_bin == K).all()


@pytest.mark.parametrize("sid", list(VARIANTS))
def test_stored_frames_lie_in_their_true_bins(ingested: Ingested, sid: str) -> None:
    stored, truth, t_s = _stored(ingested, sid)
    row, col = true_bins(canonical_state(truth.moves, t_s), truth.protocol)
    same = (row == stored.row.to_numpy()) & (col == stored.col.to_numpy())
    assert same.mean() >= 0.98, f"{same.mean():.3f} in their true bin"


@pytest.mark.parametrize("sid", list(VARIANTS))
def test_stored_poses_match_the_generator(ingested: Ingested, sid: str) -> None:
    stored, truth, t_s = _stored(ingested, sid)
    position, quat = truth.frame.pose(canonical_state(truth.moves, t_s), truth.protocol)
    error_mm = np.linalg.norm(stored[["x_mm", "y_mm", "z_mm"]].to_numpy() - position, axis=1)
    assert error_mm.max() < 2.0, f"max {error_mm.max():.2f} mm"
    dot = np.abs(np.sum(stored[["qx", "qy", "qz", "qw"]].to_numpy() * quat, axis=1))
    assert np.degrees(2 * np.arccos(np.clip(dot, 0, 1))).max() < 1.0
    time_error_ns = np.abs(stored.timestamp_ns.to_numpy() - _ns(t_s))
    assert time_error_ns.max() < 1_000_000


def test_sync_methods(ingested: Ingested) -> None:
    subjects = open_dataset(ingested.grids).subjects.set_index("subject_id")
    assert subjects.sync_method.to_dict() == {sid: v.sync_method for sid, v in VARIANTS.items()}
    assert (subjects.n_sweeps == ROWS).all()


@pytest.mark.parametrize("sid", list(VARIANTS))
def test_stored_images_are_the_source_frames(ingested: Ingested, sid: str) -> None:
    """The image region was found, and each stored image is its source frame cut out and resized."""
    ds = open_dataset(ingested.grids)
    box = [int(v) for v in ds.subjects.set_index("subject_id").crop[sid]]
    assert np.abs(np.array([*box[:2], box[0] + box[2], box[1] + box[3]]) - US_EDGES).max() <= 2, box
    stored, truth, _ = _stored(ingested, sid)
    stored = stored.sort_values(["row", "col", "slot"])
    images = ds.load_frames(sid).reshape(-1, *STORED_HW).astype(np.float64)
    x, y, w, h = box
    expected = [
        cv2.resize(g[y : y + h, x : x + w], STORED_HW[::-1], interpolation=cv2.INTER_AREA)
        for g in render(
            canonical_state(truth.moves, truth.frame_time_s[stored.source_frame_index.to_numpy()])
        )
    ]
    error = np.abs(images - np.stack(expected)).mean(axis=(1, 2))
    assert error.max() < 4.0, f"mean absolute error up to {error.max():.1f} gray levels"
