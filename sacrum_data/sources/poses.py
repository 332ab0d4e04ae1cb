"""The probe's pose in a ROS recording: pose streams found, one chosen, read as a clean PoseTrack.

A pose stream is a topic whose messages are or contain a ``geometry_msgs/Pose`` or ``Transform``
(PoseStamped, PoseWithCovarianceStamped, TransformStamped, Odometry, iiwa_msgs/CartesianPose, ...)
or a chain of TF frames: every ancestor -> descendant chain of the tree that ``/tf`` and
``/tf_static`` build, composed edge by edge, if it holds at least one ``/tf`` edge.
"""

from __future__ import annotations

import logging
from collections.abc import Collection, Iterator, Sequence
from dataclasses import dataclass, replace
from operator import attrgetter
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy.spatial.transform import Rotation, Slerp

from sacrum_data.errors import RecordingError
from sacrum_data.records import Float64Array, Int64Array, PoseCandidate, PoseKind, PoseTrack
from sacrum_data.sources.bags import Recording, stamp_ns

__all__ = ["find_pose_candidates", "read_pose_track", "select_pose_candidate"]

_LOG = logging.getLogger(__name__)

POSE_TYPE = "geometry_msgs/msg/Pose"
TRANSFORM_TYPE = "geometry_msgs/msg/Transform"
HEADER_TYPE = "std_msgs/msg/Header"
TF_TYPES = frozenset({"tf2_msgs/msg/TFMessage", "tf/msg/tfMessage"})
STATIC_SUFFIX = "_static"
MOVING_POSITION_MM = 5.0
"""A stream moves if its positions span more than this (bounding-box diagonal) ..."""
MOVING_ANGLE_DEG = 5.0
"""... or its orientation turns more than this away from the first sample."""
MAX_BACKWARD_FRACTION = 0.01
"""Up to this share of stamps may go backwards (then they are sorted); more is an error."""
MAX_REORDER_NS = 20_000_000
"""Backward steps up to 20 ms are recording jitter, however many: the poses are sorted by stamp."""
CLOCK_NOTE_S = 1.0
"""Header stamps and log times further apart than this (median) are noted."""
_MAX_DEPTH = 6
_MAX_LISTED = 20
_MAX_BAD_LISTED = 5
_NS_PER_S = 1_000_000_000
_M_TO_MM = 1000.0

Edge = tuple[str, str]


@dataclass(frozen=True)
class _PoseField:
    """Where a pose sits in a message type: '' is the message itself; header_path None: no header."""

    field_path: str
    header_path: str | None
    is_transform: bool


@dataclass(frozen=True)
class _Samples:
    """Raw poses of one stream in reading order; N samples.

    Attributes:
        index: (N,) message index on the topic.
        stamp_ns: (N,) header stamps.
        log_time_ns: (N,) log times.
        position_m: (N, 3) metres.
        orientation_xyzw: (N, 4) quaternions as recorded (not normalised).
    """

    index: Int64Array
    stamp_ns: Int64Array
    log_time_ns: Int64Array
    position_m: Float64Array
    orientation_xyzw: Float64Array
    frame_id: str = ""
    child_frame: str = ""

    def __len__(self) -> int:
        return int(self.index.shape[0])

    def take(self, keep: npt.NDArray[np.bool_] | npt.NDArray[np.intp]) -> _Samples:
        """The samples selected by a mask or an index array."""
        return replace(
            self,
            index=self.index[keep],
            stamp_ns=self.stamp_ns[keep],
            log_time_ns=self.log_time_ns[keep],
            position_m=self.position_m[keep],
            orientation_xyzw=self.orientation_xyzw[keep],
        )


class _Rows:
    """Collects samples of one stream while reading."""

    def __init__(self) -> None:
        self.index: list[int] = []
        self.stamp: list[int] = []
        self.log: list[int] = []
        self.values: list[tuple[float, ...]] = []
        self.frame_id = ""
        self.child_frame = ""

    def add(self, index: int, stamp: int, log_time: int, values: tuple[float, ...]) -> None:
        self.index.append(index)
        self.stamp.append(stamp)
        self.log.append(log_time)
        self.values.append(values)

    def to_samples(self) -> _Samples:
        values = np.array(self.values, dtype=np.float64).reshape(-1, 7)
        return _Samples(
            np.array(self.index, dtype=np.int64),
            np.array(self.stamp, dtype=np.int64),
            np.array(self.log, dtype=np.int64),
            values[:, :3].copy(),
            values[:, 3:].copy(),
            self.frame_id,
            self.child_frame,
        )


@dataclass(frozen=True)
class _TfEdge:
    parent: str
    child: str
    static: bool
    samples: _Samples


def find_pose_candidates(recording: Recording) -> list[PoseCandidate]:
    """Return every stream in ``recording`` that could be the probe pose, with count, rate and motion.

    Message topics come first (by topic), then per TF topic its direct edges, then composed chains.
    Reads every candidate topic once.
    """
    fields = _find_pose_topics(recording)
    tf_topics = _tf_topic_pairs(recording)
    wanted = set(fields) | set(tf_topics) | {s for s in tf_topics.values() if s}
    samples, edges = _read_streams(recording, fields, wanted - set(fields))
    candidates = [
        _message_candidate(topic, recording.topics[topic].msgtype, field, samples[topic])
        for topic, field in fields.items()
    ]
    for topic, static_topic in tf_topics.items():
        tree = _build_tree(edges.get(topic, {}), edges.get(static_topic, {}) if static_topic else {})
        chains = sorted(_iter_chains(tree), key=lambda c: (len(c) > 1, c[0].parent, c[-1].child, len(c)))
        candidates += [_chain_candidate(topic, recording.topics[topic].msgtype, chain) for chain in chains]
    _LOG.info("%s: %d pose candidates", recording.path, len(candidates))
    return candidates


def select_pose_candidate(
    candidates: Sequence[PoseCandidate],
    *,
    topic: str | None,
    frames: tuple[str, str] | None,
    path: Path,
) -> PoseCandidate:
    """Choose the probe pose stream: the one moving candidate, or the one named by topic and frames.

    Args:
        candidates: From ``find_pose_candidates``.
        topic: The topic to use (``--pose-topic``), or None to detect.
        frames: (parent, child) of a TF chain (``--pose-frames``), or None.
        path: The recording, to name it in errors.

    Raises:
        RecordingError: Nothing matches what was named, several moving candidates remain, or none moves.
    """
    if not candidates:
        raise RecordingError(
            f"'{path}' holds no pose stream: no PoseStamped, Pose, PoseWithCovarianceStamped, "
            "TransformStamped, Odometry or TF topic, nor a message type containing a Pose."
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


def _tf_topic_pairs(recording: Recording) -> dict[str, str | None]:
    """Dynamic TF topics -> their static partner ('/tf' -> '/tf_static'), if recorded."""
    tf_topics = [t for t, info in recording.topics.items() if info.msgtype in TF_TYPES]
    return {
        topic: (topic + STATIC_SUFFIX if topic + STATIC_SUFFIX in tf_topics else None)
        for topic in tf_topics
        if not topic.endswith(STATIC_SUFFIX)
    }


def _value_getter(field: _PoseField) -> Any:
    parts = ("translation", "rotation") if field.is_transform else ("position", "orientation")
    names = [f"{parts[0]}.{a}" for a in "xyz"] + [f"{parts[1]}.{a}" for a in "xyzw"]
    return attrgetter(*(_join(field.field_path, name) for name in names))


def _read_streams(
    recording: Recording, fields: dict[str, _PoseField], tf_topics: Collection[str]
) -> tuple[dict[str, _Samples], dict[str, dict[Edge, _Samples]]]:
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


def _parse_pose_stamped(recording: Recording, topic: str) -> _Samples | None:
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
    return _Samples(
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
) -> tuple[dict[str, _Samples], dict[str, dict[Edge, _Samples]]]:
    """One pass over the message topics in ``fields`` and the TF topics."""
    rows = {topic: _Rows() for topic in fields}
    values = {topic: _value_getter(field) for topic, field in fields.items()}
    headers = {t: attrgetter(f.header_path) if f.header_path else None for t, f in fields.items()}
    edge_rows: dict[str, dict[Edge, _Rows]] = {topic: {} for topic in tf_topics}
    counts = dict.fromkeys([*fields, *tf_topics], 0)
    for topic, log_time, message in recording.messages([*fields, *tf_topics]):
        index = counts[topic]
        counts[topic] = index + 1
        if topic in edge_rows:
            _add_transforms(edge_rows[topic], index, log_time, message)
            continue
        header = headers[topic]
        stamp = stamp_ns(header(message)) if header is not None else log_time
        rows[topic].add(index, stamp, log_time, values[topic](message))
        if index == 0:
            _set_frames(rows[topic], message, header)
    samples = {topic: topic_rows.to_samples() for topic, topic_rows in rows.items()}
    edges = {t: {e: r.to_samples() for e, r in by_edge.items()} for t, by_edge in edge_rows.items()}
    return samples, edges


def _set_frames(rows: _Rows, message: Any, header: Any) -> None:
    rows.frame_id = str(header(message).frame_id) if header is not None else ""
    rows.child_frame = str(getattr(message, "child_frame_id", ""))


def _add_transforms(rows: dict[Edge, _Rows], index: int, log_time: int, message: Any) -> None:
    for stamped in message.transforms:
        edge = (str(stamped.header.frame_id).lstrip("/"), str(stamped.child_frame_id).lstrip("/"))
        if (edge_rows := rows.get(edge)) is None:
            edge_rows = rows[edge] = _Rows()
            edge_rows.frame_id, edge_rows.child_frame = edge
        t, r = stamped.transform.translation, stamped.transform.rotation
        edge_rows.add(index, stamp_ns(stamped.header), log_time, (t.x, t.y, t.z, r.x, r.y, r.z, r.w))


# --- candidates ------------------------------------------------------------------------------


def _is_moving(samples: _Samples) -> bool:
    """Whether the finite samples span more than MOVING_POSITION_MM or turn more than MOVING_ANGLE_DEG."""
    quat = samples.orientation_xyzw
    norms = np.linalg.norm(quat, axis=1)
    ok = np.isfinite(samples.position_m).all(axis=1) & np.isfinite(norms) & (norms > 1e-12)
    if np.count_nonzero(ok) < 2:
        return False
    position = samples.position_m[ok]
    span_mm = float(np.linalg.norm(position.max(axis=0) - position.min(axis=0))) * _M_TO_MM
    unit = quat[ok] / norms[ok, None]
    cos_half = np.clip(np.abs(unit @ unit[0]), 0.0, 1.0)
    angle_deg = float(np.degrees(2 * np.arccos(cos_half.min())))
    return span_mm > MOVING_POSITION_MM or angle_deg > MOVING_ANGLE_DEG


def _rate_hz(samples: _Samples) -> float:
    if len(samples) < 2:
        return 0.0
    span_ns = int(samples.log_time_ns.max() - samples.log_time_ns.min())
    return (len(samples) - 1) * _NS_PER_S / span_ns if span_ns > 0 else 0.0


def _message_candidate(topic: str, msgtype: str, field: _PoseField, samples: _Samples) -> PoseCandidate:
    return PoseCandidate(
        topic=topic,
        msgtype=msgtype,
        kind=PoseKind.MESSAGE,
        count=len(samples),
        rate_hz=_rate_hz(samples),
        moving=_is_moving(samples),
        parent_frame=samples.frame_id,
        child_frame=samples.child_frame,
        field_path=field.field_path,
    )


def _build_tree(dynamic: dict[Edge, _Samples], static: dict[Edge, _Samples]) -> dict[str, _TfEdge]:
    """child -> the edge that places it; a /tf edge wins over /tf_static, then the one seen most."""
    tree: dict[str, _TfEdge] = {}
    edges = [_TfEdge(p, c, False, s) for (p, c), s in dynamic.items()]
    edges += [_TfEdge(p, c, True, s) for (p, c), s in static.items()]
    for edge in edges:
        known = tree.get(edge.child)
        if known is None or (known.static, -len(known.samples)) > (edge.static, -len(edge.samples)):
            if known is not None and known.parent != edge.parent:
                _LOG.warning("TF frame %s has two parents (%s, %s)", edge.child, known.parent, edge.parent)
            tree[edge.child] = edge
    return tree


def _iter_chains(tree: dict[str, _TfEdge]) -> Iterator[list[_TfEdge]]:
    """Every ancestor -> descendant edge list with at least one /tf edge."""
    for descendant in sorted(tree):
        chain: list[_TfEdge] = []
        frame, seen = descendant, set()
        while frame in tree and frame not in seen:
            seen.add(frame)
            chain.insert(0, tree[frame])
            frame = tree[frame].parent
            if any(not edge.static for edge in chain):
                yield list(chain)


def _chain_candidate(topic: str, msgtype: str, chain: list[_TfEdge]) -> PoseCandidate:
    dynamic = [edge for edge in chain if not edge.static]
    fastest = max(dynamic, key=lambda edge: len(edge.samples))
    return PoseCandidate(
        topic=topic,
        msgtype=msgtype,
        kind=PoseKind.TF,
        count=len(fastest.samples),
        rate_hz=_rate_hz(fastest.samples),
        moving=any(_is_moving(edge.samples) for edge in dynamic),
        parent_frame=chain[0].parent,
        child_frame=chain[-1].child,
    )


def _describe(candidates: Sequence[PoseCandidate]) -> str:
    items = [f"{c.label} ({c.count} @ {c.rate_hz:.1f} Hz)" for c in candidates[:_MAX_LISTED]]
    more = f" and {len(candidates) - _MAX_LISTED} more" if len(candidates) > _MAX_LISTED else ""
    return "[" + ", ".join(items) + "]" + more


# --- reading one track -------------------------------------------------------------------------


def _read_message_stream(recording: Recording, candidate: PoseCandidate) -> tuple[_Samples, list[str]]:
    field = _find_pose_field(recording, candidate.msgtype)
    if field is None or field.field_path != candidate.field_path:
        raise RecordingError(
            f"'{candidate.topic}' in '{recording.path}' has no pose at '{candidate.field_path}'; "
            "find the candidates of this recording with find_pose_candidates."
        )
    samples = _read_streams(recording, {candidate.topic: field}, ())[0][candidate.topic]
    where = f"'{candidate.topic}' in '{recording.path}'"
    return _clean(samples, where, candidate.label, has_header=field.header_path is not None)


def _read_chain(recording: Recording, candidate: PoseCandidate) -> tuple[_Samples, list[str]]:
    static_topic = _tf_topic_pairs(recording).get(candidate.topic)
    topics = [candidate.topic] + ([static_topic] if static_topic else [])
    edges = _read_streams(recording, {}, topics)[1]
    tree = _build_tree(edges[candidate.topic], edges[static_topic] if static_topic else {})
    chain = _find_chain(tree, candidate.parent_frame, candidate.child_frame)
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
    samples, compose_notes = _compose(cleaned, candidate.label)
    return replace(samples, frame_id=candidate.parent_frame, child_frame=candidate.child_frame), [
        *notes,
        *compose_notes,
    ]


def _find_chain(tree: dict[str, _TfEdge], parent: str, child: str) -> list[_TfEdge] | None:
    chain: list[_TfEdge] = []
    frame = child
    while frame != parent:
        if frame not in tree or len(chain) > len(tree):
            return None
        chain.insert(0, tree[frame])
        frame = tree[frame].parent
    return chain or None


def _compose(chain: list[_TfEdge], label: str) -> tuple[_Samples, list[str]]:
    """Compose the chain at the stamps of its fastest /tf edge; others interpolated, statics constant."""
    reference = max((e for e in chain if not e.static), key=lambda e: len(e.samples)).samples
    times = reference.stamp_ns
    keep = np.ones(len(times), dtype=bool)
    position_m = np.zeros((len(times), 3))
    rotation = Rotation.identity(len(times))
    for edge in chain:
        if edge.static or len(edge.samples) == 1:  # constant: the last value holds
            part_position, part_rotation = edge.samples.position_m[-1], edge.samples.orientation_xyzw[-1]
        else:
            part_position, part_rotation, inside = _interpolate(edge.samples, times)
            keep &= inside
        position_m = position_m + rotation.apply(part_position)
        rotation = rotation * Rotation.from_quat(part_rotation)
    composed = replace(reference, position_m=position_m, orientation_xyzw=rotation.as_quat())
    notes = []
    if n_outside := int(np.count_nonzero(~keep)):
        notes.append(
            f"{label}: dropped {n_outside} poses outside the time range of another edge of the chain"
        )
    return composed.take(keep), notes


def _interpolate(
    samples: _Samples, times_ns: Int64Array
) -> tuple[Float64Array, Float64Array, npt.NDArray[np.bool_]]:
    """Positions (M, 3), quaternions (M, 4) and an inside-the-range mask (M,) of an edge at ``times_ns``.

    Position is linear, orientation SLERP; outside the edge's time range the end values hold.
    """
    if np.array_equal(samples.stamp_ns, times_ns):
        return samples.position_m, samples.orientation_xyzw, np.ones(len(times_ns), dtype=bool)
    origin = samples.stamp_ns[0]
    known_s = (samples.stamp_ns - origin) / _NS_PER_S
    query_s = (times_ns - origin) / _NS_PER_S
    inside = (query_s >= known_s[0]) & (query_s <= known_s[-1])
    query_s = np.clip(query_s, known_s[0], known_s[-1])
    position = np.column_stack([np.interp(query_s, known_s, samples.position_m[:, k]) for k in range(3)])
    rotation = Slerp(known_s, Rotation.from_quat(samples.orientation_xyzw))(query_s)
    return position, rotation.as_quat(), inside


# --- cleaning ----------------------------------------------------------------------------------


def _clean(samples: _Samples, where: str, label: str, *, has_header: bool) -> tuple[_Samples, list[str]]:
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


def _check_values(samples: _Samples, where: str) -> None:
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


def _describe_clock_offset(samples: _Samples, label: str) -> str:
    offset_s = float(np.median(samples.log_time_ns - samples.stamp_ns)) / _NS_PER_S
    if abs(offset_s) <= CLOCK_NOTE_S:
        return ""
    relation = "behind" if offset_s > 0 else "ahead of"
    return (
        f"{label}: header stamps are {abs(offset_s):.3f} s {relation} the log times (median; simulation "
        "time or an unsynchronised clock?); the header stamps are used as time"
    )


def _sort_by_stamp(samples: _Samples, where: str, label: str, notes: list[str]) -> _Samples:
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


def _drop_repeated_stamps(samples: _Samples, label: str, notes: list[str]) -> _Samples:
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
