"""PLUS transforms as pose streams: each `<From>To<To>Transform` per frame with its status, the candidates
for the probe's pose, the one chosen (by name, or the one that moves), and that one as a PoseTrack.

A transform is a row-major 4x4 matrix taking `<From>` coordinates to `<To>` coordinates; its translation
is in the `<To>` frame's unit, millimetres for PLUS's trackers. Frames whose image or chosen transform is
not OK (or that have no timestamp) are dropped and counted. A transform the file does not hold may be
composed from two that share their `To` frame: ProbeToReference = inv(ReferenceToTracker) ProbeToTracker.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from sacrum_data import quaternions
from sacrum_data.errors import RecordingError
from sacrum_data.records import BoolArray, Float64Array, PoseCandidate, PoseKind, PoseTrack
from sacrum_data.sources.plus.sequence import PlusSequence
from sacrum_data.sources.pose_samples import (
    MOVING_ANGLE_DEG,
    MOVING_POSITION_MM,
    PoseSamples,
    is_moving,
    rate_hz,
)

__all__ = [
    "SequenceTransform",
    "choose_transform",
    "read_plus_pose_track",
    "read_transforms",
    "transform_candidates",
    "usable_frames",
]

MSGTYPE = "PLUS transform"
_SUFFIX = "Transform"
_STATUS = "TransformStatus"
_NAME = re.compile(r"(.+?)To([A-Z].*)")
_SCALE_NOTE = 0.01
"""A rotation block whose axes' lengths differ from 1 by more than this holds a scale (pixel size)."""
_HINT = "pass --pose-transform NAME (or 'pose_transform: NAME' in session.yaml)"


@dataclass(frozen=True)
class SequenceTransform:
    """One transform of a sequence over its N frames."""

    name: str
    """As PLUS names it, without the `Transform` suffix: `ProbeToTracker`."""
    matrices: Float64Array
    """(N, 4, 4); NaN in frames that have none."""
    ok: BoolArray
    """(N,) the frame has the matrix and its status is OK (a missing status field counts as OK)."""

    @property
    def frames(self) -> tuple[str, str]:
        """(from, to): ('Probe', 'Tracker') for ProbeToTracker; ('', name) for a name not so built."""
        match = _NAME.fullmatch(self.name)
        return (match[1], match[2]) if match else ("", self.name)

    def describe(self) -> str:
        """'ProbeToTracker (21 OK of 21)'."""
        return f"{self.name} ({int(self.ok.sum())} OK of {len(self.ok)})"


def read_transforms(sequence: PlusSequence) -> list[SequenceTransform]:
    """Every transform the sequence's frames hold, in first-seen order.

    Raises:
        RecordingError: a matrix that is not 16 numbers (naming the frame and field).
    """
    names = [f[: -len(_SUFFIX)] for f in sequence.field_names() if f.endswith(_SUFFIX) and f != _SUFFIX]
    transforms = []
    for name in names:
        field = name + _SUFFIX
        matrices = np.full((sequence.n_frames, 4, 4), np.nan)
        ok = np.zeros(sequence.n_frames, dtype=bool)
        present = [i for i, fields in enumerate(sequence.frame_fields) if field in fields]
        texts = [sequence.frame_fields[i][field] for i in present]
        matrices[present] = _matrices(texts, sequence, present, field)
        for index in present:
            ok[index] = sequence.frame_fields[index].get(name + _STATUS, "OK").strip().upper() == "OK"
        transforms.append(SequenceTransform(name, matrices, ok & np.isfinite(matrices).all(axis=(1, 2))))
    return transforms


def _matrices(texts: list[str], sequence: PlusSequence, frames: list[int], field: str) -> Float64Array:
    """(len(texts), 4, 4) from 16 numbers each, parsed in one go (a long sequence has 10^5 of them)."""
    words = [text.split() for text in texts]
    try:
        if all(len(w) == 16 for w in words):
            return np.array(words, dtype=np.float64).reshape(-1, 4, 4)
    except ValueError:
        pass
    bad = next(k for k, w in enumerate(words) if not _sixteen_numbers(w))
    index, text = frames[bad], texts[bad]
    raise RecordingError(
        f"'{sequence.path}' frame {index}: {field} is not 16 numbers (a 4x4 matrix): {text[:80]!r}."
    )


def _sixteen_numbers(words: list[str]) -> bool:
    try:
        return len([float(w) for w in words]) == 16
    except ValueError:
        return False


def usable_frames(sequence: PlusSequence, transform: SequenceTransform) -> BoolArray:
    """(N,) frames with an OK image, an OK `transform` and a timestamp: the ones ingest keeps."""
    return sequence.image_ok() & transform.ok & sequence.timestamps_ns()[1]


def transform_candidates(sequence: PlusSequence, transforms: list[SequenceTransform]) -> list[PoseCandidate]:
    """The transforms that could be the probe's pose (OK in at least two frames), with count, rate, motion."""
    candidates = []
    for transform in transforms:
        samples = _samples(sequence, transform, usable_frames(sequence, transform))
        if len(samples) < 2:
            continue
        source, target = transform.frames
        candidates.append(
            PoseCandidate(
                topic=transform.name,
                msgtype=MSGTYPE,
                kind=PoseKind.SEQUENCE,
                count=len(samples),
                rate_hz=rate_hz(samples),
                moving=is_moving(samples),
                parent_frame=target,
                child_frame=source,
            )
        )
    return candidates


def choose_transform(sequence: PlusSequence, named: str | None) -> SequenceTransform:
    """The transform named (with or without its `Transform` suffix), else the one moving candidate.

    Raises:
        RecordingError: no transform; the named one is neither there nor composable, or is OK in fewer
            than two frames; unnamed, none or several move (the error lists them).
    """
    transforms = read_transforms(sequence)
    listed = ", ".join(t.describe() for t in transforms)
    if not transforms:
        raise RecordingError(
            f"'{sequence.path}' holds no transforms (no Seq_FrameNNNN_<Name>Transform fields): no probe pose."
        )
    if named is not None:
        chosen = _find(transforms, named.strip().removesuffix(_SUFFIX))
        if chosen is None:
            raise RecordingError(
                f"Transform '{named}' is not in '{sequence.path}' nor composed from its transforms: "
                f"{listed}; {_HINT} with one of these."
            )
        if int(usable_frames(sequence, chosen).sum()) < 2:
            raise RecordingError(
                f"Transform '{chosen.name}' in '{sequence.path}' is usable in fewer than 2 frames "
                f"({chosen.describe()}); {_HINT} with another: {listed}."
            )
        return chosen
    candidates = transform_candidates(sequence, transforms)
    moving = [c.topic for c in candidates if c.moving]
    if len(moving) == 1:
        return next(t for t in transforms if t.name == moving[0])
    if not moving:
        raise RecordingError(
            f"No transform moves in '{sequence.path}' (every OK one spans < {MOVING_POSITION_MM:g} mm and "
            f"< {MOVING_ANGLE_DEG:g} deg): {listed}. Is the probe tracked?"
        )
    several = ", ".join(t.describe() for t in transforms if t.name in moving)
    raise RecordingError(f"Several transforms move in '{sequence.path}': {several}; {_HINT} for the probe's.")


def _find(transforms: list[SequenceTransform], name: str) -> SequenceTransform | None:
    by_name = {t.name: t for t in transforms} | {t.name.lower(): t for t in transforms}
    found = by_name.get(name) or by_name.get(name.lower())
    if found is not None:
        return found
    match = _NAME.fullmatch(name)
    if match is None:
        return None
    moving, reference = match[1], match[2]
    for a in transforms:
        for b in transforms:
            if a.frames[0] == moving and b.frames[0] == reference and a.frames[1] == b.frames[1] != "":
                composed = np.linalg.inv(np.where(b.ok[:, None, None], b.matrices, np.eye(4))) @ a.matrices
                return SequenceTransform(name, composed, a.ok & b.ok)
    return None


def read_plus_pose_track(sequence: PlusSequence, named: str | None) -> PoseTrack:
    """The probe's pose track from a sequence: the chosen transform in its usable frames, times in ns.

    Positions are the matrices' translations (mm); orientations the nearest rotation to their 3x3 block
    (a calibrated `ImageTo...` transform scales by the pixel size: the scale is dropped, and noted).

    Raises:
        RecordingError: as `choose_transform`.
    """
    chosen = choose_transform(sequence, named)
    keep = usable_frames(sequence, chosen)
    samples = _samples(sequence, chosen, keep)
    notes = _dropped_note(sequence, chosen, keep)
    notes += _rotation_notes(chosen.name, chosen.matrices[keep, :3, :3])
    order = np.argsort(samples.stamp_ns, kind="stable")
    if np.any(np.diff(samples.stamp_ns) < 0):
        notes.append(f"{chosen.name}: timestamps not in frame order; the poses were sorted by time")
        samples = samples.take(order)
    repeated = np.concatenate([[False], np.diff(samples.stamp_ns) == 0])
    if repeated.any():
        notes.append(f"{chosen.name}: dropped {int(repeated.sum())} poses with a repeated timestamp")
        samples = samples.take(~repeated)
    source, target = chosen.frames
    candidate = PoseCandidate(
        chosen.name, MSGTYPE, PoseKind.SEQUENCE, len(samples), rate_hz(samples), is_moving(samples),
        parent_frame=target, child_frame=source,
    )  # fmt: skip
    return PoseTrack(
        timestamp_ns=samples.stamp_ns,
        log_time_ns=samples.log_time_ns,
        position_mm=samples.position_m * 1e3,
        orientation_xyzw=samples.orientation_xyzw,
        source=candidate,
        frame_id=target,
        notes=tuple(notes),
    )


def _samples(sequence: PlusSequence, transform: SequenceTransform, keep: BoolArray) -> PoseSamples:
    """The kept frames' poses (positions in metres, as PoseSamples hold them; unit quaternions)."""
    index = np.flatnonzero(keep).astype(np.int64)
    stamps = sequence.timestamps_ns()[0][index]
    matrices = transform.matrices[index]
    u, _, vt = np.linalg.svd(matrices[:, :3, :3])
    # The nearest rotation to each block (its polar factor); a mirrored block loses its last axis' sign.
    u[:, :, 2] *= np.sign(np.linalg.det(u @ vt))[:, None]
    quat = quaternions.from_matrix(u @ vt)
    return PoseSamples(index, stamps, stamps.copy(), matrices[:, :3, 3] * 1e-3, quat.reshape(-1, 4))


def _dropped_note(sequence: PlusSequence, transform: SequenceTransform, keep: BoolArray) -> list[str]:
    dropped = int((~keep).sum())
    if not dropped:
        return []
    reasons = {
        "image status not OK": int((~sequence.image_ok()).sum()),
        f"{transform.name}TransformStatus not OK or missing": int((~transform.ok).sum()),
        "no timestamp": int((~sequence.timestamps_ns()[1]).sum()),
    }
    listed = ", ".join(f"{why}: {n}" for why, n in reasons.items() if n)
    return [f"{transform.name}: dropped {dropped} of {len(keep)} frames ({listed})"]


def _rotation_notes(name: str, blocks: Float64Array) -> list[str]:
    notes = []
    lengths = np.linalg.norm(blocks, axis=1)
    if blocks.size and np.abs(lengths - 1.0).max() > _SCALE_NOTE:
        scale = ", ".join(f"{v:.4g}" for v in np.median(lengths, axis=0))
        notes.append(f"{name}: scales its axes by {scale} (a pixel size?); its rotation is used")
    mirrored = int((np.linalg.det(blocks) < 0).sum()) if blocks.size else 0
    if mirrored:
        notes.append(f"{name}: mirrors in {mirrored} frames; the nearest rotation is used")
    return notes
