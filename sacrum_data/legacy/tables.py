"""A legacy subject as the dataset's rows: poses from the position CSV, bins, frames and labels.

Pure functions over parsed records (`patient_file.py`, `positions_csv.py`); `subject_files.py` reads the
files and `subject_grid.py` makes the grid (`dataset.rows.subject_grid`) from these rows.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
import pandas as pd

from sacrum_data.dataset import BinRows, FrameRows
from sacrum_data.legacy.positions_csv import PositionTable

LABEL_SOURCE = "legacy"
"""bins.label_source of imported goal bins (labels.LabelSource.LEGACY)."""
NOMINAL_FPS = 30
"""The published data has no clock: timestamp_ns = frame number at the grabber's 30 fps."""
FLAG_LEGACY = "legacy"
FLAG_NO_POSITIONS = "legacy-no-positions"
FLAG_POSITIONS_MISSING = "legacy-positions-missing"
FLAG_NO_ROTATION = "legacy-no-rotation"
FLAG_ROTATION_MISSING = "legacy-rotation-missing"
_IDENTITY = np.array([0.0, 0.0, 0.0, 1.0])
_MAX_DET_ERROR = 0.1
"""A rotation matrix whose determinant is further than this from 1 is no rotation: treated as missing."""


@dataclass(frozen=True)
class FramePoses:
    """Per distinct frame number of a subject: position, orientation and what the CSV gave."""

    position_mm: npt.NDArray[np.float64]
    """(n, 3); 0 where the CSV has none."""
    quat_xyzw: npt.NDArray[np.float64]
    """(n, 4), canonical (w >= 0); identity where the CSV has none."""
    has_position: npt.NDArray[np.bool_]
    has_rotation: npt.NDArray[np.bool_]
    rotation_from: str
    """r11..r33, e1..e3 or none (the columns the CSV has)."""


def frame_poses(numbers: npt.NDArray[np.int64], table: PositionTable | None) -> FramePoses:
    """Positions and orientations of the given (distinct) frame numbers, from the CSV rows that have them."""
    n = len(numbers)
    position = np.zeros((n, 3))
    quat = np.tile(_IDENTITY, (n, 1))
    has_position = np.zeros(n, bool)
    has_rotation = np.zeros(n, bool)
    if table is None:
        return FramePoses(position, quat, has_position, has_rotation, "none")
    index = {int(f): i for i, f in enumerate(table.frame)}
    where = np.array([index.get(int(f), -1) for f in numbers], np.int64)
    found = np.flatnonzero(where >= 0)
    rows = where[found]
    has_position[found] = np.isfinite(table.position_mm[rows]).all(axis=1)
    position[has_position] = table.position_mm[where[has_position]]
    rotation_from, quats, valid = _orientations(table, rows)
    quat[found[valid]] = quats[valid]
    has_rotation[found[valid]] = True
    return FramePoses(position, quat, has_position, has_rotation, rotation_from)


def _orientations(
    table: PositionTable, rows: npt.NDArray[np.int64]
) -> tuple[str, npt.NDArray[np.float64], npt.NDArray[np.bool_]]:
    """The columns used, (m, 4) canonical quaternions of the given CSV rows and which rows have one."""
    from scipy.spatial.transform import Rotation

    quats = np.tile(_IDENTITY, (len(rows), 1))
    if table.rotation is not None:
        matrices = table.rotation[rows]
        finite = np.asarray(np.isfinite(matrices).all(axis=(1, 2)), bool)
        det = np.linalg.det(np.where(finite[:, None, None], matrices, np.eye(3)))
        valid: npt.NDArray[np.bool_] = finite & (np.abs(det - 1) < _MAX_DET_ERROR)
        if valid.any():
            quats[valid] = Rotation.from_matrix(matrices[valid]).as_quat(canonical=True)
        return "r11..r33", quats, valid
    if table.euler_rad is not None:
        angles = table.euler_rad[rows]
        valid = np.asarray(np.isfinite(angles).all(axis=1), bool)
        if valid.any():
            # transforms3d's default axes ('sxyz': static x, y, z), which the authors' export used.
            quats[valid] = Rotation.from_euler("xyz", angles[valid]).as_quat(canonical=True)
        return "e1..e3", quats, valid
    return "none", quats, np.zeros(len(rows), bool)


def along_sweep_mm(position: npt.NDArray[np.float64], has: npt.NDArray[np.bool_]) -> npt.NDArray[np.float64]:
    """[rows, cols, k] distance along each row's sweep (its principal axis, pointing to higher cols), mm.

    Args:
        position: [rows, cols, k, 3] mm.
        has: [rows, cols, k] whether the frame has a position; 0 where not.
    """
    along = np.zeros(has.shape)
    cols = np.broadcast_to(np.arange(has.shape[1])[:, None], has.shape[1:])
    for row in range(has.shape[0]):
        points = position[row][has[row]]
        if len(points) < 2:
            continue
        centre = points.mean(axis=0)
        axis = np.linalg.svd(points - centre, full_matrices=False)[2][0]
        projection = (position[row] - centre) @ axis
        if np.dot(projection[has[row]], cols[has[row]] - cols[has[row]].mean()) < 0:
            projection = -projection
        along[row] = np.where(has[row], projection - projection[has[row]].min(), 0.0)
    return along


def _label_columns(goals: tuple[tuple[int, int], ...] | None, rows: int, cols: int) -> dict[str, Any] | None:
    if goals is None:
        return None  # unlabelled: the writer stores nulls
    is_goal = np.zeros((rows, cols), bool)
    for row, col in goals:
        is_goal[row, col] = True
    n = rows * cols
    return {
        "is_sacrum": is_goal.reshape(-1),
        "label_source": [LABEL_SOURCE] * n,
        "label_annotator": [None] * n,
        "labelled_at": pd.Series([None] * n, dtype="datetime64[us, UTC]"),
    }


def subject_flags(poses: FramePoses, repeated_bins: int) -> list[str]:
    """The subjects row's flags: legacy, what the CSV lacked, and repeated-frames where bins repeat one."""
    flags = [FLAG_LEGACY]
    if not poses.has_position.any():
        flags.append(FLAG_NO_POSITIONS)
    elif not poses.has_position.all():
        flags.append(FLAG_POSITIONS_MISSING)
    if not poses.has_rotation.any():
        flags.append(FLAG_NO_ROTATION)
    elif not poses.has_rotation.all():
        flags.append(FLAG_ROTATION_MISSING)
    if repeated_bins:
        flags.append("repeated-frames")
    return flags


def grid_rows(
    numbers: npt.NDArray[np.int64],
    goals: tuple[tuple[int, int], ...] | None,
    inverse: npt.NDArray[np.int64],
    poses: FramePoses,
) -> tuple[BinRows, FrameRows]:
    """A subject's bins (with its labels) and frames rows.

    Args:
        numbers: [rows, cols, k] PNG numbers of each bin's frames.
        goals: goal bins (row, col); None = unlabelled.
        inverse: [rows, cols, k] index of each frame in `poses` (its distinct numbers, sorted).
        poses: the pose of every distinct frame number.
    """
    rows, cols, k = numbers.shape
    position = poses.position_mm[inverse]  # [rows, cols, k, 3]
    has = poses.has_position[inverse]
    counts = np.maximum(has.sum(axis=2, keepdims=True), 1)
    centre = (position * has[..., None]).sum(axis=2, keepdims=True) / counts[..., None]
    distance = np.where(has, np.linalg.norm(position - centre, axis=-1), 0.0)
    distinct = np.array([[len(set(numbers[r, c].tolist())) for c in range(cols)] for r in range(rows)])
    bins = BinRows(
        center_mm=centre[:, :, 0],
        n_candidates=distinct,
        repeated=distinct < k,
        labels=_label_columns(goals, rows, cols),
        # The published files do not say where a bin's edges were, so no frame is known to lie past them.
        frames_outside=np.zeros((rows, cols), dtype=np.int32),
        outside_mm=np.zeros((rows, cols)),
    )
    frame_rows = FrameRows(
        source_frame_index=numbers,
        timestamp_ns=numbers.astype(np.int64) * 1_000_000_000 // NOMINAL_FPS,
        position_mm=position,
        quat_xyzw=poses.quat_xyzw[inverse],
        sweep_index=np.broadcast_to(np.arange(rows)[:, None, None], numbers.shape),
        along_sweep_mm=along_sweep_mm(position, has),
        distance_to_center_mm=distance,
    )
    return bins, frame_rows
