"""What a user checks before ingesting: the recordings of a subject folder, read but not ingested.

A folder whose frames are missing, or a bare pose recording (a .bag, .mcap or .db3 file, a rosbag2
folder), is inspected as far as its poses go: topics, candidates, the probe's stream and why, its
sweeps; what ingest would still need is a problem.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path

from sacrum_data.errors import RecordingError, SacrumDataError, SyncError
from sacrum_data.ingest.clock.choice import clock_is_estimated, time_frames
from sacrum_data.ingest.clock.motion import image_delay_ms, sync_from_motion
from sacrum_data.ingest.clock.result import SyncConfig, SyncResult
from sacrum_data.ingest.decode import DecodedFrames, decode_frames
from sacrum_data.ingest.discover import (
    FrameSourceKind,
    SubjectInputs,
    discover_subject,
    find_image_topics,
    find_subject_folders,
    plus_inputs,
)
from sacrum_data.ingest.probe_track import read_probe_track
from sacrum_data.ingest.session import SESSION_FILE, SessionSettings, read_session
from sacrum_data.ingest.settings import IngestConfig, SubjectSettings, resolve
from sacrum_data.ingest.sweeps import SweepLayout, find_sweeps
from sacrum_data.records import PoseCandidate, PoseTrack
from sacrum_data.sources.bags import MessageTypes, find_recordings, open_recording, parse_message_types
from sacrum_data.sources.plus import is_plus_suffix, read_plus_sequence, read_transforms, transform_candidates
from sacrum_data.sources.pose_candidates import find_pose_candidates, pose_log_span_ns
from sacrum_data.sources.pose_selection import describe_choice, select_pose_candidate
from sacrum_data.sources.poses import read_pose_track
from sacrum_data.sources.video import probe_video

RECORDING_SUFFIXES = (".bag", ".mcap", ".db3")
_NS_TO_S = 1e-9


@dataclass(frozen=True)
class TopicLine:
    """One topic of the pose recording."""

    topic: str
    msgtype: str
    count: int


@dataclass(frozen=True)
class PoseSummary:
    """What a pose recording says about the probe, as far as it could be read."""

    recording: Path
    topics: tuple[TopicLine, ...] = ()
    candidates: tuple[PoseCandidate, ...] = ()
    span_s: float = 0.0
    """First to last log time over the pose topics (a PLUS sequence: over its timestamps)."""
    chosen: PoseCandidate | None = None
    why: str = ""
    """Why `chosen` is the probe's pose (the one moving, the end of a robot's TF chain, named, ...)."""
    n_poses: int = 0
    track_s: float = 0.0
    """First to last header stamp of the chosen stream, after cleaning."""
    notes: tuple[str, ...] = ()
    """What was noticed reading the chosen stream (duplicates dropped, clocks that disagree, ...)."""
    sweeps: tuple[str, ...] = ()


@dataclass(frozen=True)
class _PoseReading:
    """A pose recording read as far as it goes: the track and its sweeps, when found."""

    summary: PoseSummary
    track: PoseTrack | None = None
    layout: SweepLayout | None = None
    problems: tuple[str, ...] = ()


@dataclass(frozen=True)
class Inspection:
    """Everything found in one subject folder or recording; `problems` holds what ingest would stop at."""

    name: str
    """The subject id, or a bare recording's file name."""
    path: Path
    poses: PoseSummary
    inputs: SubjectInputs | None = None
    """None when the frames were not found (a bare recording, a folder without video)."""
    video: str = ""
    n_frames: int = 0
    sync: str = ""
    crop: str = ""
    latency: str = ""
    """With recorded frame times: the latency they were moved back by, and where the image's slide puts
    the images."""
    problems: tuple[str, ...] = ()


def inspect_path(path: Path, config: IngestConfig | None = None) -> Iterator[Inspection]:
    """Inspect a recording (ROS or PLUS), a subject folder, or every subject folder of a raw folder.

    Raises:
        SacrumDataError: when a folder's inputs cannot even be found (see ``inspect_subject``).
    """
    config = config or IngestConfig()
    if is_recording(path):
        yield inspect_recording(path, config)
    elif is_plus_suffix(path) or _is_subject(path):
        yield inspect_subject(path, config)
    else:
        for folder in find_subject_folders(path):
            yield inspect_subject(folder, config)


def is_recording(path: Path) -> bool:
    """Whether ``path`` is a bare ROS recording: a .bag, .mcap or .db3 file, or a rosbag2 folder."""
    if path.is_dir():
        return (path / "metadata.yaml").is_file()
    return path.suffix in RECORDING_SUFFIXES


def inspect_recording(path: Path, config: IngestConfig | None = None) -> Inspection:
    """Inspect a bare ROS recording with the command line's settings (no session.yaml is read).

    A recording with image messages is inspected as a subject whose frames are in the bag.

    Raises:
        RecordingError: the recording cannot be opened.
    """
    session = SessionSettings()
    if find_image_topics(path):
        name = path.name.split(".")[0]
        inputs = SubjectInputs(name, path.parent, FrameSourceKind.BAG, path, path, None, session)
        return _inspect_inputs(inputs, config or IngestConfig())
    reading = _inspect_poses(path, None, resolve(config or IngestConfig(), session))
    missing = (
        f"no video: ingest needs the frames beside '{path.name}': put it in a subject folder with the "
        "grabber's video (.mp4 .avi .mkv .mov) or a PNG folder with frames.csv, or record image messages"
    )
    return Inspection(path.name, path, reading.summary, problems=(*reading.problems, missing))


def inspect_subject(folder: Path, config: IngestConfig | None = None) -> Inspection:
    """Read a subject folder (or a bare PLUS sequence file) as ingest would and report it; problems are
    collected, not raised. A folder whose frames cannot be found is inspected as far as its poses go.

    Raises:
        SacrumDataError: only when the folder's pose recording cannot even be found, or session.yaml
            is invalid.
    """
    config = config or IngestConfig()
    if is_plus_suffix(folder):
        return _inspect_inputs(plus_inputs(folder), config)
    try:
        inputs = discover_subject(folder)
    except RecordingError as error:
        found = _poses_alone(folder, config, str(error))
        if found is None:
            raise
        return found
    return _inspect_inputs(inputs, config)


def _poses_alone(folder: Path, config: IngestConfig, problem: str) -> Inspection | None:
    """The folder's one pose recording inspected alone (its frames were not found), or None."""
    session = read_session(folder)
    recordings = [p for p in find_recordings(folder) if session.poses in (None, p.name)]
    if len(recordings) != 1:
        return None
    listed = session.message_types
    types = parse_message_types(listed, folder / SESSION_FILE) if listed else None
    reading = _inspect_poses(recordings[0], types, resolve(config, session))
    return Inspection(folder.name, folder, reading.summary, problems=(*reading.problems, problem))


def _inspect_inputs(inputs: SubjectInputs, config: IngestConfig) -> Inspection:
    settings = resolve(config, inputs.session)
    if inputs.frame_kind == FrameSourceKind.PLUS:
        reading = _inspect_plus_poses(inputs, settings)
    else:
        reading = _inspect_poses(inputs.poses, inputs.message_types, settings)
    found = Inspection(inputs.subject_id, inputs.folder, reading.summary, inputs, _describe_frames(inputs))
    track, layout = reading.track, reading.layout
    if track is None or layout is None:
        return replace(found, problems=reading.problems)
    try:
        with_video_times = inputs.timestamps is not None
        measure_shift = clock_is_estimated(inputs) or with_video_times
        decoded = decode_frames(
            inputs, config.frame_size_hw, measure_shift=measure_shift, pose_transform=settings.pose_transform
        )
        sync = time_frames(inputs, decoded, layout, settings, track=track)
        latency = _describe_latency(decoded, layout, track, sync) if with_video_times else ""
    except SacrumDataError as error:
        return replace(found, problems=(str(error),))
    return replace(
        found,
        n_frames=len(decoded.images),
        sync=f"{sync.method.value}: offset {sync.offset_ns * 1e-9:.3f} s at frame {sync.offset_frame} (the "
        f"first in the first sweep), residual {sync.residual_ms:.1f} ms, "
        f"confidence {sync.confidence:.2f}" + "".join(f"; {n}" for n in sync.notes),
        crop=f"{decoded.crop} ({_crop_origin(inputs, decoded)})",
        latency=latency,
    )


def _inspect_poses(path: Path, types: MessageTypes | None, settings: SubjectSettings) -> _PoseReading:
    """The pose recording as far as it can be read: the track when one is chosen, the problems met."""
    with open_recording(path, types) as bag:
        candidates = tuple(find_pose_candidates(bag))
        span = pose_log_span_ns(bag)
        summary = PoseSummary(
            path,
            tuple(TopicLine(t, i.msgtype, i.count) for t, i in sorted(bag.topics.items())),
            candidates,
            (span[1] - span[0]) * _NS_TO_S if span else 0.0,
        )
        try:
            chosen = select_pose_candidate(
                candidates,
                topic=settings.pose_topic,
                frames=settings.pose_frames,
                path=path,
                undefined=bag.undefined_topics(),
            )
            summary = replace(
                summary,
                chosen=chosen,
                why=describe_choice(chosen, topic=settings.pose_topic, frames=settings.pose_frames),
            )
            track = read_pose_track(bag, chosen)
        except SacrumDataError as error:
            return _PoseReading(summary, problems=(str(error),))
    return _with_track(summary, track, settings)


def _inspect_plus_poses(inputs: SubjectInputs, settings: SubjectSettings) -> _PoseReading:
    """A PLUS sequence's transforms (with how many frames are OK), those that could be the probe's, and
    the chosen one's track."""
    sequence = read_plus_sequence(inputs.poses)
    transforms = read_transforms(sequence)
    lines = tuple(
        TopicLine(t.name, f"PLUS transform, OK in {int(t.ok.sum())} of {sequence.n_frames} frames", len(t.ok))
        for t in transforms
    )
    summary = PoseSummary(inputs.poses, lines, tuple(transform_candidates(sequence, transforms)))
    try:
        track = read_probe_track(inputs, settings)
    except SacrumDataError as error:
        return _PoseReading(summary, problems=(str(error),))
    why = "named (pose_transform)" if settings.pose_transform else "the only transform that moves"
    span_s = (track.timestamp_ns[-1] - track.timestamp_ns[0]) * _NS_TO_S if len(track) else 0.0
    summary = replace(summary, span_s=span_s, chosen=track.source, why=why)
    return _with_track(summary, track, settings)


def _with_track(summary: PoseSummary, track: PoseTrack, settings: SubjectSettings) -> _PoseReading:
    """The summary with the track's size, span and sweeps; sweeps not found are the problem."""
    span_s = (track.timestamp_ns[-1] - track.timestamp_ns[0]) * _NS_TO_S if len(track) else 0.0
    summary = replace(summary, n_poses=len(track), track_s=span_s, notes=track.notes)
    try:
        layout = find_sweeps(track, settings.sweep_config())
    except SacrumDataError as error:
        return _PoseReading(summary, track, problems=(str(error),))
    sweeps = tuple(
        f"row {s.row}: {s.length_mm:.0f} mm, lateral {s.lateral_mm:.0f} mm, "
        f"{(s.end_ns - s.start_ns) * 1e-9:.1f} s{' (reversed)' if s.reversed_ else ''}"
        for s in layout.sweeps
    )
    return _PoseReading(replace(summary, sweeps=sweeps), track, layout)


def _describe_latency(decoded: DecodedFrames, layout: SweepLayout, track: PoseTrack, sync: SyncResult) -> str:
    """How far before their recorded times the frames were moved, and why; beside it, where the image's
    slide puts the images (a second estimate, to a few ms where the image slides with the probe)."""
    if sync.latency_estimated:
        used = f"{sync.latency_ms:.0f} ms, estimated from the image's motion at the sweeps' edges"
    elif sync.latency_ms:
        used = f"{sync.latency_ms:g} ms, given (video_latency_ms)"
    else:
        used = "none: the recorded times are kept"
    try:
        estimate = sync_from_motion(
            decoded.pts_ns, decoded.motion, layout, SyncConfig(), decoded.shift_px, track
        )
    except SyncError as error:
        return f"{used}; not checked by the image's slide ({error})"
    delay_ms = image_delay_ms(sync, estimate, layout)
    if delay_ms is None:
        return f"{used}; not checked by the image's slide (the image does not slide with the probe)"
    return (
        f"{used}; the image's slide puts the images {delay_ms + sync.latency_ms:.0f} ms before the "
        "recorded times (the grabber's latency plus how long the scanner's image was on screen)"
    )


def _describe_frames(inputs: SubjectInputs) -> str:
    if inputs.frame_kind == FrameSourceKind.VIDEO:
        info = probe_video(inputs.frames)
        fps = f"{info.nominal_fps:.2f} fps" if info.nominal_fps else "rate unknown"
        sidecar = f", timestamps {inputs.timestamps.name}" if inputs.timestamps else ", no timestamps sidecar"
        return f"{inputs.frames.name}: {info.codec} {info.width_px}x{info.height_px}, {fps}{sidecar}"
    if inputs.frame_kind == FrameSourceKind.PLUS:
        sequence = read_plus_sequence(inputs.frames)
        times, present = sequence.timestamps_ns()
        seconds = times[present] * 1e-9
        span = f"{seconds.min():.3f}-{seconds.max():.3f} s" if present.any() else "none"
        return (
            f"{inputs.frames.name}: PLUS sequence ({sequence.container}), {sequence.n_frames} frames "
            f"{sequence.width_px}x{sequence.height_px} {sequence.element_type or '?'}, orientation "
            f"{sequence.orientation or 'not given (MF)'}, timestamps {span}"
        )
    return f"{inputs.frames.name}: {inputs.frame_kind.value}"


def _crop_origin(inputs: SubjectInputs, decoded: DecodedFrames) -> str:
    if decoded.crop_detected:
        return "detected"
    if inputs.frame_kind == FrameSourceKind.PLUS and inputs.session.crop is None:
        return "the whole frame"
    return "from session.yaml"


def _is_subject(path: Path) -> bool:
    return path.is_dir() and any(p.is_file() or (p / "metadata.yaml").exists() for p in path.iterdir())
