"""TF trees: edges from /tf and /tf_static, the parent -> child chains they make, and their composition.

An edge is rigid when it comes from ``/tf_static`` or its values never change (a static transform
republished on ``/tf``, a fixed joint): it holds its value, and the frames it joins are one rigid body.
"""

from __future__ import annotations

import logging
from collections.abc import Iterator
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import numpy.typing as npt

from sacrum_data import quaternions
from sacrum_data.records import Float64Array, Int64Array, PoseCandidate, PoseKind
from sacrum_data.sources.bags import Recording, stamp_ns
from sacrum_data.sources.pose_samples import NS_PER_S, Edge, PoseSamples, SampleRows, is_moving, rate_hz

_LOG = logging.getLogger(__name__)

TF_TYPES = frozenset({"tf2_msgs/msg/TFMessage", "tf/msg/tfMessage"})
STATIC_SUFFIX = "_static"
RIGID_POSITION_M = 1e-6
"""A /tf edge whose translation stays within this (each axis) ..."""
RIGID_QUATERNION = 1e-6
"""... and whose quaternion components stay within this (about 0.0001 deg) never moves: it is rigid."""


@dataclass(frozen=True)
class TfEdge:
    """One parent -> child transform stream, from /tf or (static) /tf_static."""

    parent: str
    child: str
    static: bool
    samples: PoseSamples
    rigid: bool = False
    """From /tf_static, or constant on /tf: its last value holds for the whole recording."""
    moves: bool = False
    """It moves as a pose stream must (``pose_samples.is_moving``)."""


@dataclass(frozen=True)
class TfChainCandidate(PoseCandidate):
    """A TF chain among a recording's pose candidates, and whether it ends at the probe."""

    probe: str = ""
    """Why its child frame is the probe's (the distal end of its tree's moving chain, and which frame
    of that rigid body); '' for the other chains, which are used only when named (``--pose-frames``)."""


def is_constant(samples: PoseSamples) -> bool:
    """Whether the samples never change beyond RIGID_POSITION_M and RIGID_QUATERNION (a fixed transform)."""
    if len(samples) < 2:
        return True
    quat = samples.orientation_xyzw * np.sign(samples.orientation_xyzw @ samples.orientation_xyzw[0])[:, None]
    return bool(
        np.ptp(samples.position_m, axis=0).max() <= RIGID_POSITION_M
        and np.ptp(quat, axis=0).max() <= RIGID_QUATERNION
    )


def tf_topic_pairs(recording: Recording) -> dict[str, str | None]:
    """Dynamic TF topics -> their static partner ('/tf' -> '/tf_static'), if recorded."""
    tf_topics = [t for t, info in recording.topics.items() if info.msgtype in TF_TYPES]
    return {
        topic: (topic + STATIC_SUFFIX if topic + STATIC_SUFFIX in tf_topics else None)
        for topic in tf_topics
        if not topic.endswith(STATIC_SUFFIX)
    }


def add_transforms(rows: dict[Edge, SampleRows], index: int, log_time: int, message: Any) -> None:
    """Add every transform of one TFMessage to the rows of its edge."""
    for stamped in message.transforms:
        edge = (str(stamped.header.frame_id).lstrip("/"), str(stamped.child_frame_id).lstrip("/"))
        if (edge_rows := rows.get(edge)) is None:
            edge_rows = rows[edge] = SampleRows()
            edge_rows.frame_id, edge_rows.child_frame = edge
        t, r = stamped.transform.translation, stamped.transform.rotation
        edge_rows.add(index, stamp_ns(stamped.header), log_time, (t.x, t.y, t.z, r.x, r.y, r.z, r.w))


def build_tree(dynamic: dict[Edge, PoseSamples], static: dict[Edge, PoseSamples]) -> dict[str, TfEdge]:
    """child -> the edge that places it; a /tf edge wins over /tf_static, then the one seen most."""
    tree: dict[str, TfEdge] = {}
    edges = [TfEdge(p, c, False, s, is_constant(s), is_moving(s)) for (p, c), s in dynamic.items()]
    edges += [TfEdge(p, c, True, s, True, False) for (p, c), s in static.items()]
    for edge in edges:
        known = tree.get(edge.child)
        if known is None or (known.static, -len(known.samples)) > (edge.static, -len(edge.samples)):
            if known is not None and known.parent != edge.parent:
                _LOG.warning("TF frame %s has two parents (%s, %s)", edge.child, known.parent, edge.parent)
            tree[edge.child] = edge
    return tree


def iter_chains(tree: dict[str, TfEdge]) -> Iterator[list[TfEdge]]:
    """Every ancestor -> descendant edge list with at least one /tf edge."""
    for descendant in sorted(tree):
        chain: list[TfEdge] = []
        frame, seen = descendant, set()
        while frame in tree and frame not in seen:
            seen.add(frame)
            chain.insert(0, tree[frame])
            frame = tree[frame].parent
            if any(not edge.static for edge in chain):
                yield list(chain)


def chain_candidate(topic: str, msgtype: str, chain: list[TfEdge], probe: str = "") -> TfChainCandidate:
    """The candidate of one chain: count and rate of its fastest /tf edge, moving if any edge moves."""
    dynamic = [edge for edge in chain if not edge.static]
    fastest = max(dynamic, key=lambda edge: len(edge.samples))
    return TfChainCandidate(
        topic=topic,
        msgtype=msgtype,
        kind=PoseKind.TF,
        count=len(fastest.samples),
        rate_hz=rate_hz(fastest.samples),
        moving=any(edge.moves for edge in dynamic),
        parent_frame=chain[0].parent,
        child_frame=chain[-1].child,
        probe=probe,
    )


def find_chain(tree: dict[str, TfEdge], parent: str, child: str) -> list[TfEdge] | None:
    """The edges from `parent` down to `child`, in order; None when `child` does not descend from it."""
    chain: list[TfEdge] = []
    frame = child
    while frame != parent:
        if frame not in tree or len(chain) > len(tree):
            return None
        chain.insert(0, tree[frame])
        frame = tree[frame].parent
    return chain or None


def compose_chain(chain: list[TfEdge], label: str) -> tuple[PoseSamples, list[str]]:
    """Compose the chain at the stamps of its fastest moving edge; others interpolated, rigid edges fixed."""
    moving = [e for e in chain if not e.rigid] or [e for e in chain if not e.static]
    reference = max(moving, key=lambda e: len(e.samples)).samples
    times = reference.stamp_ns
    keep = np.ones(len(times), dtype=bool)
    position_m = np.zeros((len(times), 3))
    rotation = np.tile([0.0, 0.0, 0.0, 1.0], (len(times), 1))
    for edge in chain:
        if edge.rigid:  # constant: the last value holds
            part_position, part_rotation = edge.samples.position_m[-1], edge.samples.orientation_xyzw[-1]
        else:
            part_position, part_rotation, inside = interpolate_samples(edge.samples, times)
            keep &= inside
        position_m = position_m + quaternions.rotate(rotation, part_position)
        rotation = quaternions.multiply(rotation, quaternions.normalized(part_rotation))
    composed = replace(reference, position_m=position_m, orientation_xyzw=rotation)
    notes = []
    if n_outside := int(np.count_nonzero(~keep)):
        notes.append(
            f"{label}: dropped {n_outside} poses outside the time range of another edge of the chain"
        )
    return composed.take(keep), notes


def interpolate_samples(
    samples: PoseSamples, times_ns: Int64Array
) -> tuple[Float64Array, Float64Array, npt.NDArray[np.bool_]]:
    """Positions (M, 3), quaternions (M, 4) and an inside-the-range mask (M,) of an edge at ``times_ns``.

    Position is linear, orientation SLERP; outside the edge's time range the end values hold.
    """
    if np.array_equal(samples.stamp_ns, times_ns):
        return samples.position_m, samples.orientation_xyzw, np.ones(len(times_ns), dtype=bool)
    origin = samples.stamp_ns[0]
    known_s = (samples.stamp_ns - origin) / NS_PER_S
    query_s = (times_ns - origin) / NS_PER_S
    inside = (query_s >= known_s[0]) & (query_s <= known_s[-1])
    query_s = np.clip(query_s, known_s[0], known_s[-1])
    position = np.column_stack([np.interp(query_s, known_s, samples.position_m[:, k]) for k in range(3)])
    return position, quaternions.slerp(known_s, samples.orientation_xyzw, query_s), inside
