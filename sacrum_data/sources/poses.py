"""The probe's pose in a ROS recording: pose streams found, one chosen, read as a clean PoseTrack.

A pose stream is a topic whose messages are or contain a ``geometry_msgs/Pose`` or ``Transform``
(PoseStamped, PoseWithCovarianceStamped, TransformStamped, Odometry, iiwa_msgs/CartesianPose, ...)
or a chain of TF frames: every ancestor -> descendant chain of the tree that ``/tf`` and
``/tf_static`` build, composed edge by edge, if it holds at least one ``/tf`` edge.
"""

from __future__ import annotations

import logging
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass, replace
from operator import attrgetter
from pathlib import Path
from typing import Any

import numpy as np

from sacrum_data.errors import RecordingError
from sacrum_data.records import PoseCandidate, PoseKind, PoseTrack
from sacrum_data.sources.bags import Recording, stamp_ns
from sacrum_data.sources.pose_samples import (
    MOVING_ANGLE_DEG,
    MOVING_POSITION_MM,
    NS_PER_S,
    Edge,
    PoseSamples,
    SampleRows,
    is_moving,
    rate_hz,
)
from sacrum_data.sources.tf import (
    TF_TYPES,
    add_transforms,
    build_tree,
    chain_candidate,
    compose_chain,
    find_chain,
    iter_chains,
    tf_topic_pairs,
)

__all__ = ["find_pose_candidates", "read_pose_track", "select_pose_candidate"]

_LOG = logging.getLogger(__name__)

POSE_TYPE = "geometry_msgs/msg/Pose"
TRANSFORM_TYPE = "geometry_msgs/msg/Transform"
HEADER_TYPE = "std_msgs/msg/Header"
MAX_BACKWARD_FRACTION = 0.01
"""Up to this share of stamps may go backwards (then they are sorted); more is an error."""
MAX_REORDER_NS = 20_000_000
"""Backward steps up to 20 ms are recording jitter, however many: the poses are sorted by stamp."""
CLOCK_NOTE_S = 1.0
"""Header stamps and log times further apart than this (median) are noted."""
_MAX_DEPTH = 6
_MAX_LISTED = 20
_MAX_BAD_LISTED = 5
_M_TO_MM = 1000.0


@dataclass(frozen=True)
class _PoseField:
    """Where a pose sits in a message type: '' is the message itself; header_path None: no header."""

    field_path: str
    header_path: str | None
    is_transform: bool


def find_pose_candidates(recording: Recording) -> list[PoseCandidate]:
    """Return every stream in ``recording`` that could be the probe pose, with count, rate and motion.

    Message topics come first (by topic), then per TF topic its direct edges, then composed chains.
    Reads every candidate topic once.
    """
    fields = _find_pose_topics(recording)
    tf_topics = tf_topic_pairs(recording)
    wanted = set(fields) | set(tf_topics) | {s for s in tf_topics.values() if s}
    samples, edges = _read_streams(recording, fields, wanted - set(fields))
    candidates = [
        _message_candidate(topic, recording.topics[topic].msgtype, field, samples[topic])
        for topic, field in fields.items()
    ]
    for topic, static_topic in tf_topics.items():
        tree = build_tree(edges.get(topic, {}), edges.get(static_topic, {}) if static_topic else {})
        chains = sorted(iter_chains(tree), key=lambda c: (len(c) > 1, c[0].parent, c[-1].child, len(c)))
        candidates += [chain_candidate(topic, recording.topics[topic].msgtype, chain) for chain in chains]
    _LOG.info("%s: %d pose candidates", recording.path, len(candidates))
    return candidates


def select_pose_candidate(
    candidates: Sequence[PoseCandidate],
    *,
    topic: str | None,
    frames: tuple[str, str] | None,
    path: Path,
    undefined: Mapping[str, str] | None = None,
) -> PoseCandidate:
    """Choose the probe pose stream: the one moving candidate, or the one named by topic and frames.

    Args:
        candidates: From ``find_pose_candidates``.
        topic: The topic to use (``--pose-topic``), or None to detect.
        frames: (parent, child) of a TF chain (``--pose-frames``), or None.
        path: The recording, to name it in errors.
        undefined: Topics whose type the recording does not define (``Recording.undefined_topics``),
            named in the error when there is no candidate.

    Raises:
        RecordingError: Nothing matches what was named, several moving candidates remain, or none moves.
    """
    if not candidates:
        hint = ""
        if undefined:
            listed = ", ".join(f"{t} ({msgtype})" for t, msgtype in sorted(undefined.items()))
            hint = (
                f" It stores no definition of the types of {listed}: give their .msg text under "
                "'message_types' in session.yaml."
            )
        raise RecordingError(
            f"'{path}' holds no pose stream: no PoseStamped, Pose, PoseWithCovarianceStamped, "
            f"TransformStamped, Odometry or TF topic, nor a message type containing a Pose.{hint}"
        )
    pool = _filter_named(candidates, topic, frames, path)
    moving = [c for c in pool if c.moving]
    if len(moving) == 1:
        return moving[0]
    if not moving:
        raise RecordingError(
            f"No pose stream moves in '{path}' (all span < {MOVING_POSITION_MM:g} mm and "
            f"< {MOVING_ANGLE_DEG:g} deg): {_describe(pool)}. Is the probe pose recorded?"
        )
    advice = "Pass --pose-topic TOPIC"
    if any(c.kind == PoseKind.TF for c in moving):
        advice += " (and --pose-frames PARENT,CHILD for a TF chain)"
    raise RecordingError(
        f"Several pose streams move in '{path}': {_describe(moving)}. {advice} to choose the probe pose."
    )


def _filter_named(
    candidates: Sequence[PoseCandidate], topic: str | None, frames: tuple[str, str] | None, path: Path
) -> list[PoseCandidate]:
    pool = list(candidates)
    if topic is not None:
        pool = [c for c in pool if c.topic == topic]
        if not pool:
            raise RecordingError(
                f"Pose topic '{topic}' not found in '{path}'; pose topics: "
                f"{sorted({c.topic for c in candidates})}. Pass --pose-topic with one of these."
            )
    if frames is not None:
        wanted = tuple(frame.strip().lstrip("/") for frame in frames)
        tf_pool = [c for c in pool if c.kind == PoseKind.TF]
        pool = [c for c in tf_pool if (c.parent_frame, c.child_frame) == wanted]
        if not pool:
            raise RecordingError(
                f"TF chain {wanted[0]}->{wanted[1]} not found in '{path}'; chains: {_describe(tf_pool)}. "
                "Pass --pose-frames PARENT,CHILD with one of these."
            )
    return pool


def read_pose_track(recording: Recording, candidate: PoseCandidate) -> PoseTrack:
    """Read the candidate as a PoseTrack: header-stamp time, mm, unit quaternions, sorted, de-duplicated.

    TF chains are composed at the stamps of their fastest moving edge (the others interpolated:
    position linear, orientation SLERP; static edges constant).

    Raises:
        RecordingError: The candidate is not in this recording, a pose is invalid (zero or NaN
            quaternion, NaN position: file, topic, message index and stamp), or the stamps are unusable.
    """
    if candidate.topic not in recording.topics:
        raise RecordingError(
            f"Pose topic '{candidate.topic}' not found in '{recording.path}'; "
            f"topics: {list(recording.topics)}. Use the candidates of this recording."
        )
    if candidate.kind == PoseKind.TF:
        samples, notes = _read_chain(recording, candidate)
    else:
        samples, notes = _read_message_stream(recording, candidate)
    norms = np.linalg.norm(samples.orientation_xyzw, axis=1, keepdims=True)
    notes = [*recording.notes, *notes]
    _LOG.info("%s: read %d poses from %s", recording.path, len(samples), candidate.label)
    return PoseTrack(
        timestamp_ns=samples.stamp_ns,
        log_time_ns=samples.log_time_ns,
        position_mm=samples.position_m * _M_TO_MM,
        orientation_xyzw=samples.orientation_xyzw / norms,
        source=candidate,
        frame_id=samples.frame_id,
        notes=tuple(notes),
    )


# --- finding pose fields and reading streams ---------------------------------------------------


def _find_pose_topics(recording: Recording) -> dict[str, _PoseField]:
    fields = {}
    for topic, info in recording.topics.items():
        if info.msgtype in TF_TYPES or not info.count:
            continue
        if (field := _find_pose_field(recording, info.msgtype)) is not None:
            fields[topic] = field
    return fields


def _find_pose_field(recording: Recording, msgtype: str) -> _PoseField | None:
    """The first Pose or Transform field in definition order (depth first; arrays are skipped)."""

    def walk(typename: str, path: str, header_path: str | None, depth: int) -> _PoseField | None:
        if typename in (POSE_TYPE, TRANSFORM_TYPE):
            return _PoseField(path, header_path, typename == TRANSFORM_TYPE)
        fields = recording.field_types(typename)
        if depth >= _MAX_DEPTH:
            return None
        if fields.get("header") == HEADER_TYPE:
            header_path = _join(path, "header")
        for name, field_type in fields.items():
            if field_type.endswith("[]") or "/" not in field_type or field_type == HEADER_TYPE:
                continue
            if (found := walk(field_type, _join(path, name), header_path, depth + 1)) is not None:
                return found
        return None

    return walk(msgtype, "", None, 0)


def _join(path: str, name: str) -> str:
    return f"{path}.{name}" if path else name


def _value_getter(field: _PoseField) -> Any:
    parts = ("translation", "rotation") if field.is_transform else ("position", "orientation")
    names = [f"{parts[0]}.{a}" for a in "xyz"] + [f"{parts[1]}.{a}" for a in "xyzw"]
    return attrgetter(*(_join(field.field_path, name) for name in names))


def _read_streams(
    recording: Recording, fields: dict[str, _PoseField], tf_topics: Collection[str]
) -> tuple[dict[str, PoseSamples], dict[str, dict[Edge, PoseSamples]]]:
    """The message topics in ``fields`` and the TF topics, each decoded once per open recording."""
    cache = recording.cache
    for topic, field in fields.items():
        key = ("pose", topic, repr(field))
        if (
            key not in cache
            and recording.topics[topic].msgtype == POSE_STAMPED
            and field.field_path == "pose"
        ):
            fast = _parse_pose_stamped(recording, topic)
            if fast is not None:
                cache[key] = fast
    todo_fields = {t: f for t, f in fields.items() if ("pose", t, repr(f)) not in cache}
    todo_tf = [t for t in tf_topics if ("tf", t) not in cache]
    if todo_fields or todo_tf:
        samples, edges = _decode_streams(recording, todo_fields, todo_tf)
        cache.update({("pose", t, repr(todo_fields[t])): v for t, v in samples.items()})
        cache.update({("tf", t): v for t, v in edges.items()})
    return (
        {t: cache[("pose", t, repr(f))] for t, f in fields.items()},
        {t: cache[("tf", t)] for t in tf_topics},
    )


POSE_STAMPED = "geometry_msgs/msg/PoseStamped"


def _parse_pose_stamped(recording: Recording, topic: str) -> PoseSamples | None:
    """PoseStamped read straight from its bytes, ten times faster than deserializing each message.

    In both ROS1 and little-endian CDR serialization the stamp sits at bytes 4-12 (after the ROS1
    seq, or the CDR encapsulation header) and the pose is the last 56 bytes (7 float64). The first
    message is also deserialized and must agree, else None: the caller decodes every message.
    """
    log_times, raws = [], []
    first: Any = None
    for log_time, raw, decode in recording.raw_messages(topic):
        if first is None:
            first = decode(raw)
        log_times.append(log_time)
        raws.append(raw)
    if first is None or any(len(r) != len(raws[0]) for r in raws):
        return None
    blob = np.frombuffer(b"".join(raws), dtype=np.uint8).reshape(len(raws), -1)
    sec = blob[:, 4:8].copy().view("<i4")[:, 0].astype(np.int64)
    nsec = blob[:, 8:12].copy().view("<u4")[:, 0].astype(np.int64)
    values = blob[:, -56:].copy().view("<f8")
    pose = first.pose
    expected = (
        pose.position.x,
        pose.position.y,
        pose.position.z,
        pose.orientation.x,
        pose.orientation.y,
        pose.orientation.z,
        pose.orientation.w,
    )
    if sec[0] * 10**9 + nsec[0] != stamp_ns(first.header) or not np.array_equal(values[0], expected):
        return None
    return PoseSamples(
        np.arange(len(raws), dtype=np.int64),
        sec * 10**9 + nsec,
        np.asarray(log_times, dtype=np.int64),
        values[:, :3].copy(),
        values[:, 3:].copy(),
        str(first.header.frame_id),
        "",
    )


def _decode_streams(
    recording: Recording, fields: dict[str, _PoseField], tf_topics: Collection[str]
) -> tuple[dict[str, PoseSamples], dict[str, dict[Edge, PoseSamples]]]:
    """One pass over the message topics in ``fields`` and the TF topics."""
    rows = {topic: SampleRows() for topic in fields}
    values = {topic: _value_getter(field) for topic, field in fields.items()}
    headers = {t: attrgetter(f.header_path) if f.header_path else None for t, f in fields.items()}
    edge_rows: dict[str, dict[Edge, SampleRows]] = {topic: {} for topic in tf_topics}
    counts = dict.fromkeys([*fields, *tf_topics], 0)
    for topic, log_time, message in recording.messages([*fields, *tf_topics]):
        index = counts[topic]
        counts[topic] = index + 1
        if topic in edge_rows:
            add_transforms(edge_rows[topic], index, log_time, message)
            continue
        header = headers[topic]
        stamp = stamp_ns(header(message)) if header is not None else log_time
        rows[topic].add(index, stamp, log_time, values[topic](message))
        if index == 0:
            _set_frames(rows[topic], message, header)
    samples = {topic: topic_rows.to_samples() for topic, topic_rows in rows.items()}
    edges = {t: {e: r.to_samples() for e, r in by_edge.items()} for t, by_edge in edge_rows.items()}
    return samples, edges


def _set_frames(rows: SampleRows, message: Any, header: Any) -> None:
    rows.frame_id = str(header(message).frame_id) if header is not None else ""
    rows.child_frame = str(getattr(message, "child_frame_id", ""))


# --- candidates ------------------------------------------------------------------------------


def _message_candidate(topic: str, msgtype: str, field: _PoseField, samples: PoseSamples) -> PoseCandidate:
    return PoseCandidate(
        topic=topic,
        msgtype=msgtype,
        kind=PoseKind.MESSAGE,
        count=len(samples),
        rate_hz=rate_hz(samples),
        moving=is_moving(samples),
        parent_frame=samples.frame_id,
        child_frame=samples.child_frame,
        field_path=field.field_path,
    )


def _describe(candidates: Sequence[PoseCandidate]) -> str:
    items = [f"{c.label} ({c.count} @ {c.rate_hz:.1f} Hz)" for c in candidates[:_MAX_LISTED]]
    more = f" and {len(candidates) - _MAX_LISTED} more" if len(candidates) > _MAX_LISTED else ""
    return "[" + ", ".join(items) + "]" + more


# --- reading one track -------------------------------------------------------------------------


def _read_message_stream(recording: Recording, candidate: PoseCandidate) -> tuple[PoseSamples, list[str]]:
    field = _find_pose_field(recording, candidate.msgtype)
    if field is None or field.field_path != candidate.field_path:
        raise RecordingError(
            f"'{candidate.topic}' in '{recording.path}' has no pose at '{candidate.field_path}'; "
            "find the candidates of this recording with find_pose_candidates."
        )
    samples = _read_streams(recording, {candidate.topic: field}, ())[0][candidate.topic]
    where = f"'{candidate.topic}' in '{recording.path}'"
    return _clean(samples, where, candidate.label, has_header=field.header_path is not None)


def _read_chain(recording: Recording, candidate: PoseCandidate) -> tuple[PoseSamples, list[str]]:
    static_topic = tf_topic_pairs(recording).get(candidate.topic)
    topics = [candidate.topic] + ([static_topic] if static_topic else [])
    edges = _read_streams(recording, {}, topics)[1]
    tree = build_tree(edges[candidate.topic], edges[static_topic] if static_topic else {})
    chain = find_chain(tree, candidate.parent_frame, candidate.child_frame)
    if chain is None or all(edge.static for edge in chain):
        raise RecordingError(
            f"TF chain {candidate.parent_frame}->{candidate.child_frame} not found on '{candidate.topic}' "
            f"in '{recording.path}'; frames: {sorted(tree)}. Pass --pose-frames PARENT,CHILD with a chain."
        )
    notes: list[str] = []
    cleaned = []
    for edge in chain:
        where = f"'{candidate.topic}' edge {edge.parent}->{edge.child} in '{recording.path}'"
        if edge.static:
            _check_values(edge.samples, where)
            cleaned.append(edge)
            continue
        label = f"{candidate.topic} {edge.parent}->{edge.child}"
        samples, edge_notes = _clean(edge.samples, where, label, has_header=True)
        cleaned.append(replace(edge, samples=samples))
        notes += edge_notes
    samples, compose_notes = compose_chain(cleaned, candidate.label)
    return replace(samples, frame_id=candidate.parent_frame, child_frame=candidate.child_frame), [
        *notes,
        *compose_notes,
    ]


# --- cleaning ----------------------------------------------------------------------------------


def _clean(
    samples: PoseSamples, where: str, label: str, *, has_header: bool
) -> tuple[PoseSamples, list[str]]:
    """Validate, pick the clock, sort, de-duplicate; return the samples and what was noted."""
    if not len(samples):
        raise RecordingError(f"No poses on {where}; choose another --pose-topic.")
    _check_values(samples, where)
    notes: list[str] = []
    if not has_header:
        notes.append(f"{label}: messages have no header; log times are used as time")
    elif not samples.stamp_ns.any():
        samples = replace(samples, stamp_ns=samples.log_time_ns.copy())
        notes.append(f"{label}: every header stamp is 0; log times are used as time")
    elif note := _describe_clock_offset(samples, label):
        notes.append(note)
    samples = _sort_by_stamp(samples, where, label, notes)
    samples = _drop_repeated_stamps(samples, label, notes)
    return samples, notes


def _check_values(samples: PoseSamples, where: str) -> None:
    norms = np.linalg.norm(samples.orientation_xyzw, axis=1)
    bad = ~(np.isfinite(samples.position_m).all(axis=1) & np.isfinite(norms) & (norms > 1e-9))
    if not bad.any():
        return
    first = samples.take(bad)
    shown = range(min(len(first), _MAX_BAD_LISTED))
    listed = ", ".join(f"#{first.index[k]} (stamp {first.stamp_ns[k]} ns)" for k in shown)
    raise RecordingError(
        f"Invalid poses on {where}: {np.count_nonzero(bad)} messages have a zero or NaN quaternion or a "
        f"NaN position, e.g. message {listed}. Repair the recording or choose another --pose-topic."
    )


def _describe_clock_offset(samples: PoseSamples, label: str) -> str:
    offset_s = float(np.median(samples.log_time_ns - samples.stamp_ns)) / NS_PER_S
    if abs(offset_s) <= CLOCK_NOTE_S:
        return ""
    relation = "behind" if offset_s > 0 else "ahead of"
    return (
        f"{label}: header stamps are {abs(offset_s):.3f} s {relation} the log times (median; simulation "
        "time or an unsynchronised clock?); the header stamps are used as time"
    )


def _sort_by_stamp(samples: PoseSamples, where: str, label: str, notes: list[str]) -> PoseSamples:
    steps = np.diff(samples.stamp_ns)
    n_backward = int(np.count_nonzero(steps < 0))
    if not n_backward:
        return samples
    allowed = max(1, int(MAX_BACKWARD_FRACTION * len(steps)))
    # Messages recorded a little out of stamp order (transport jitter at high rates) are only
    # reordered; stamps that jump far back (a clock reset, sim time restarting) are no clock.
    small = bool(steps.min() >= -MAX_REORDER_NS)
    if n_backward > allowed and not small:
        first = int(np.argmax(steps < 0)) + 1
        raise RecordingError(
            f"Header stamps on {where} go backwards {n_backward} times in {len(samples)} messages "
            f"(first at message #{samples.index[first]}, stamp {samples.stamp_ns[first]} ns): they are not "
            "a usable clock. Check the publisher's clock, or choose another --pose-topic."
        )
    notes.append(f"{label}: {n_backward} header stamps went backwards; the poses were sorted by stamp")
    return samples.take(np.argsort(samples.stamp_ns, kind="stable"))


def _drop_repeated_stamps(samples: PoseSamples, label: str, notes: list[str]) -> PoseSamples:
    repeated = np.concatenate([[False], np.diff(samples.stamp_ns) == 0])
    if not repeated.any():
        return samples
    values = np.hstack([samples.position_m, samples.orientation_xyzw])
    previous = np.flatnonzero(repeated) - 1
    differing = int(np.count_nonzero((values[repeated] != values[previous]).any(axis=1)))
    detail = f" ({differing} with another pose; the first was kept)" if differing else ""
    notes.append(
        f"{label}: dropped {np.count_nonzero(repeated)} messages with a repeated header stamp{detail}"
    )
    return samples.take(~repeated)
