"""One synthetic subject: draw everything, render the session, write its recordings and hidden truth."""

from __future__ import annotations

import datetime as dt
from collections.abc import Iterator
from dataclasses import dataclass, fields, replace
from pathlib import Path

import numpy as np
import numpy.typing as npt
from scipy.spatial.transform import Rotation

from sacrum_data.dataset.staging import move_into_place, staging_folder
from sacrum_data.records import Float64Array, ItemProgress
from sacrum_data.synth.bag_writer import PoseContainer, StaticTransform, write_pose_recording
from sacrum_data.synth.frame_truth import FrameTruth
from sacrum_data.synth.grabber import GrabbedFrames
from sacrum_data.synth.plus_writer import FrameTransform, PlusSequenceWriter
from sacrum_data.synth.presets import Preset
from sacrum_data.synth.render import Renderer
from sacrum_data.synth.robot import add_pose_noise, draw_pose_stamps, patient_xy_mm, probe_poses_in_base
from sacrum_data.synth.scene import SubjectSession, draw_session, session_renderer
from sacrum_data.synth.screen import ScreenComposer, ScreenSettings
from sacrum_data.synth.trajectory import TrajectorySamples
from sacrum_data.synth.truth import SubjectTruth, write_truth
from sacrum_data.synth.video_writer import GrabberVideoWriter, VideoCodec, video_suffix

POSE_TOPIC = "/robot/probe_pose"
PLUS_TRANSFORM = "ProbeToTracker"
BASE_FRAME = "iiwa_link_0"
FLANGE_FRAME = "iiwa_link_ee"
PROBE_FRAME = "us_probe"


@dataclass(frozen=True)
class SynthOptions:
    """How a cohort is written: the preset and the file formats."""

    preset: Preset
    container: PoseContainer = PoseContainer.MCAP
    codec: VideoCodec = VideoCodec.H264


@dataclass(frozen=True)
class SubjectSummary:
    """What was written for one subject."""

    subject_id: str
    n_frames: int
    n_poses: int
    duration_s: float
    has_timestamps: bool
    n_goal_bins: int


def synthesize_subject(
    out_dir: Path,
    subject_id: str,
    seed: int,
    index: int,
    options: SynthOptions,
    progress: ItemProgress | None = None,
) -> SubjectSummary:
    """Write `out_dir/<subject_id>/` and `out_dir/_truth/<subject_id>/`, each via a staging folder.

    The same (seed, index, options) gives identical truth and identical pose messages.
    """
    session = draw_session(seed, index, options.preset)
    final, truth_final = out_dir / subject_id, out_dir / "_truth" / subject_id
    with staging_folder(final) as stage, staging_folder(truth_final) as truth_stage:
        summary = _write_staged(stage, truth_stage, subject_id, seed, index, session, options, progress)
        move_into_place(stage, final, replace=True)
        move_into_place(truth_stage, truth_final, replace=True)
    return summary


def _write_staged(
    stage: Path,
    truth_stage: Path,
    subject_id: str,
    seed: int,
    index: int,
    session: SubjectSession,
    options: SynthOptions,
    progress: ItemProgress | None,
) -> SubjectSummary:
    """Write a subject's recordings into `stage` and its truth into `truth_stage`."""
    stamp = dt.datetime.fromtimestamp(session.epoch_ns // 10**9, dt.UTC)
    if options.container == PoseContainer.PLUS:
        session = _plus_session(session)
        truths = _write_plus(stage / f"{stamp:%Y%m%d_%H%M%S}.igs.mha", session, options, progress)
        n_poses = len(session.frames.capture_s)
    else:
        n_poses = _write_poses(stage, stamp, session, options)
        video = stage / f"capture_{stamp:%Y%m%d_%H%M%S}{video_suffix(options.codec)}"
        truths = _write_video(video, subject_id, session, options, progress)
        if session.has_timestamps:
            _write_timestamps(video.with_suffix(".timestamps.csv"), session)
    truth = SubjectTruth(
        subject_id=subject_id,
        seed=seed,
        index=index,
        preset=options.preset.name.value,
        session=session,
        frame_truth=truths,
    )
    n_goals = write_truth(truth_stage, truth, session_renderer(session, options.preset))
    return SubjectSummary(
        subject_id,
        len(session.frames.capture_s),
        n_poses,
        session.trajectory.duration_s,
        session.has_timestamps,
        n_goals,
    )


def _write_poses(stage: Path, stamp: dt.datetime, session: SubjectSession, options: SynthOptions) -> int:
    """The robot's pose recording: PoseStamped in metres in the base frame, plus /tf_static."""
    rng = np.random.default_rng(np.random.SeedSequence([session.render_seed, 1]))
    t_s, repeats = draw_pose_stamps(rng, options.preset, session.trajectory.duration_s)
    samples = session.trajectory.sample(t_s)
    position_mm, quat = probe_poses_in_base(t_s, samples, session.setup, session.anatomy.skin_height_mm)
    position_mm, quat = add_pose_noise(rng, position_mm, quat, options.preset)
    stamp_ns = session.epoch_ns + np.round(t_s * 1e9).astype(np.int64)
    # The recorder receives messages a fraction of a millisecond after they were stamped, in order.
    log_ns = np.maximum.accumulate(
        stamp_ns + np.round(rng.exponential(0.15e6, t_s.size) + 2e5).astype(np.int64)
    )
    calibration = StaticTransform(FLANGE_FRAME, PROBE_FRAME, (0.0, 0.0, 0.112), (0.0, 0.0, 0.0, 1.0))
    name = (
        f"rosbag2_{stamp:%Y_%m_%d-%H_%M_%S}"
        if options.container != PoseContainer.BAG
        else f"{stamp:%Y-%m-%d-%H-%M-%S}"
    )
    write_pose_recording(
        stage,
        name,
        options.container,
        topic=POSE_TOPIC,
        frame_id=BASE_FRAME,
        stamp_ns=np.repeat(stamp_ns, repeats),
        log_time_ns=np.repeat(log_ns, repeats),
        position_m=np.repeat(position_mm, repeats, axis=0) * 1e-3,
        orientation_xyzw=np.repeat(quat, repeats, axis=0),
        static_transforms=[calibration],
        static_log_time_ns=int(log_ns[0]),
    )
    return int(repeats.sum())


def _write_video(
    path: Path, subject_id: str, session: SubjectSession, options: SynthOptions, progress: ItemProgress | None
) -> list[FrameTruth]:
    """Render every grabbed frame (once per scanner image) onto the screen and encode it."""
    frames = session.frames
    composer = ScreenComposer(_screen_settings(subject_id, session))
    truths: list[FrameTruth] = []
    n = len(frames.capture_s)
    with GrabberVideoWriter(path, options.codec) as writer:
        for i, (image, truth) in enumerate(_rendered_frames(session, options.preset)):
            truths.append(truth)
            writer.write(composer.compose(image, float(frames.capture_s[i] - frames.capture_s[0])))
            if progress is not None and (i % 200 == 0 or i + 1 == n):
                progress(i + 1, n)
    return truths


def _rendered_frames(
    session: SubjectSession, preset: Preset
) -> Iterator[tuple[npt.NDArray[np.uint8], FrameTruth]]:
    """Each grabbed frame's B-mode image and truth; a frame that repeats a scanner image repeats it."""
    frames = session.frames
    samples = session.trajectory.sample(frames.acquisition_s)
    px, py = patient_xy_mm(samples, session.setup)
    renderer = session_renderer(session, preset)
    image: npt.NDArray[np.uint8] | None = None
    for i in range(len(frames.capture_s)):
        if image is None or not frames.is_duplicate[i]:
            image, truth = _render_frame(renderer, session, samples, px, py, i)
        yield image, truth


def _plus_session(session: SubjectSession) -> SubjectSession:
    """PLUS records the images and the tracker together: the grabbed frames between the robot log's start
    and end, each with its timestamp (the same host clock as the tracker's, here the robot's)."""
    frames = session.frames
    keep = (frames.timestamp_s >= 0.0) & (frames.timestamp_s <= session.trajectory.duration_s)
    kept = GrabbedFrames(**{f.name: getattr(frames, f.name)[keep] for f in fields(GrabbedFrames)})
    return replace(session, frames=kept, has_timestamps=True)


def _write_plus(
    path: Path, session: SubjectSession, options: SynthOptions, progress: ItemProgress | None
) -> list[FrameTruth]:
    """The B-mode frames in a PLUS sequence: the probe's pose at each frame's timestamp (ProbeToTracker,
    the robot base as the tracker, mm), a static ReferenceToTracker and a StylusToTracker never seen."""
    frames = session.frames
    t_s = frames.timestamp_s
    n = len(t_s)
    rng = np.random.default_rng(np.random.SeedSequence([session.render_seed, 1]))
    samples = session.trajectory.sample(t_s)
    position_mm, quat = probe_poses_in_base(t_s, samples, session.setup, session.anatomy.skin_height_mm)
    position_mm, quat = add_pose_noise(rng, position_mm, quat, options.preset)
    probe = np.tile(np.eye(4), (n, 1, 1))
    probe[:, :3, :3] = Rotation.from_quat(quat).as_matrix()
    probe[:, :3, 3] = position_mm
    reference = np.tile(np.eye(4), (n, 1, 1))
    reference[:, :3, 3] = np.asarray(session.setup.base_offset_m) * 1e3
    ok = np.ones(n, dtype=bool)
    transforms = [
        FrameTransform(PLUS_TRANSFORM, probe, ok),
        FrameTransform("ReferenceToTracker", reference, ok),
        FrameTransform("StylusToTracker", np.tile(np.eye(4), (n, 1, 1)), ~ok),
    ]
    truths: list[FrameTruth] = []
    size_hw = options.preset.image_shape_px
    with PlusSequenceWriter(path, size_hw=size_hw, timestamps_s=t_s, transforms=transforms) as writer:
        for i, (image, truth) in enumerate(_rendered_frames(session, options.preset)):
            truths.append(truth)
            writer.write(image)
            if progress is not None and (i % 200 == 0 or i + 1 == n):
                progress(i + 1, n)
    return truths


def _render_frame(
    renderer: Renderer,
    session: SubjectSession,
    samples: TrajectorySamples,
    px: Float64Array,
    py: Float64Array,
    i: int,
) -> tuple[npt.NDArray[np.uint8], FrameTruth]:
    sweep = int(samples.sweep[i])
    gain = float(session.gain_per_sweep_db[sweep]) if sweep >= 0 else 0.0
    return renderer.render(
        float(px[i]),
        float(py[i]),
        0.0,
        contact=float(samples.contact[i]),
        gain_db=gain,
        frame_key=int(session.frames.scan_index[i]),
    )


def _screen_settings(subject_id: str, session: SubjectSession) -> ScreenSettings:
    rng = np.random.default_rng(session.render_seed)
    return ScreenSettings(
        subject_label=f"ID {subject_id}",
        gain_percent=int(rng.integers(40, 70)),
        dynamic_range_db=int(rng.choice([55, 60, 65])),
        frequency_mhz=5.0,
        depth_cm=7.0,
        frame_rate_hz=round(session.clock.scanner_rate_hz),
        start_clock_s=float(session.epoch_ns // 10**9 % 86400),
    )


def _write_timestamps(path: Path, session: SubjectSession) -> None:
    """The grabber's per-frame timestamps on the robot clock: `frame_index,timestamp_ns`."""
    stamps = session.epoch_ns + np.round(session.frames.timestamp_s * 1e9).astype(np.int64)
    with path.open("w", encoding="utf-8") as f:
        f.write("frame_index,timestamp_ns\n")
        f.writelines(f"{i},{t}\n" for i, t in enumerate(stamps.tolist()))
