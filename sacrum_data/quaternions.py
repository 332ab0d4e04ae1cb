"""Unit quaternions (x, y, z, w, scalar last, as ROS and PLUS write them), in numpy alone.

What ingest needs of rotations: normalise, compose, rotate vectors, interpolate, read matrices. scipy's
`Rotation` / `Slerp` does all of it, but importing `scipy.spatial` cost an ingest process 0.26 s of its
0.93-1.08 s of imports (warm; qhull, kd-trees, sparse and linalg come with it; docs/benchmarks.md,
issue 15's speed). The functions
follow scipy's conventions value for value (Hamilton products, `p * q` applies `q` first, SLERP along
the shorter arc from the earlier key), so the two agree to rounding; `tests/unit/test_quaternions.py`
holds them side by side. The synthesiser and the legacy tables keep scipy: no ingest runs them.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from sacrum_data.records import Float64Array


def normalized(quat: npt.ArrayLike) -> Float64Array:
    """`quat` (..., 4) scaled to unit length.

    Raises:
        ValueError: a quaternion of zero length (no rotation can be read from it).
    """
    q = np.asarray(quat, dtype=np.float64)
    norm = np.linalg.norm(q, axis=-1, keepdims=True)
    if np.any(norm == 0):
        raise ValueError("Found zero norm quaternions")
    unit: Float64Array = q / norm
    return unit


def multiply(p: npt.ArrayLike, q: npt.ArrayLike) -> Float64Array:
    """The Hamilton product p q (..., 4), broadcast: the rotation that applies `q`, then `p`."""
    p, q = np.asarray(p, dtype=np.float64), np.asarray(q, dtype=np.float64)
    p_xyz, p_w = p[..., :3], p[..., 3:]
    q_xyz, q_w = q[..., :3], q[..., 3:]
    xyz = p_w * q_xyz + q_w * p_xyz + np.cross(p_xyz, q_xyz)
    w = p_w * q_w - np.sum(p_xyz * q_xyz, axis=-1, keepdims=True)
    return np.concatenate([xyz, w], axis=-1)


def conjugate(quat: npt.ArrayLike) -> Float64Array:
    """The inverse of unit quaternions (..., 4)."""
    q = np.array(quat, dtype=np.float64)
    q[..., :3] *= -1
    return q


def rotate(quat: npt.ArrayLike, vectors: npt.ArrayLike) -> Float64Array:
    """`vectors` (..., 3) rotated by unit quaternions (..., 4), broadcast."""
    q, v = np.asarray(quat, dtype=np.float64), np.asarray(vectors, dtype=np.float64)
    u, w = q[..., :3], q[..., 3:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def from_matrix(matrices: npt.ArrayLike) -> Float64Array:
    """Unit quaternions (N, 4) of rotation matrices (N, 3, 3), by the largest of the trace and the
    diagonal (Shepperd's method, as scipy's `Rotation.from_matrix`: the same sign too)."""
    m = np.asarray(matrices, dtype=np.float64).reshape(-1, 3, 3)
    diagonal = np.diagonal(m, axis1=1, axis2=2)
    trace = diagonal.sum(axis=1)
    choice = np.argmax(np.column_stack([diagonal, trace]), axis=1)
    quat = np.empty((len(m), 4))
    by_trace = choice == 3
    quat[by_trace] = np.column_stack(
        [
            m[by_trace, 2, 1] - m[by_trace, 1, 2],
            m[by_trace, 0, 2] - m[by_trace, 2, 0],
            m[by_trace, 1, 0] - m[by_trace, 0, 1],
            1 + trace[by_trace],
        ]
    )
    for i in range(3):  # the largest diagonal element is i's: x, y or z leads
        rows = choice == i
        j, k = (i + 1) % 3, (i + 2) % 3
        quat[rows, i] = 1 - trace[rows] + 2 * m[rows, i, i]
        quat[rows, j] = m[rows, j, i] + m[rows, i, j]
        quat[rows, k] = m[rows, k, i] + m[rows, i, k]
        quat[rows, 3] = m[rows, k, j] - m[rows, j, k]
    return normalized(quat)


def slerp(times: npt.ArrayLike, keys: npt.ArrayLike, query: npt.ArrayLike) -> Float64Array:
    """Unit quaternions (M, 4) at `query` (M,), interpolated between `keys` (N, 4) at `times` (N,).

    Between two keys the rotation turns at a constant rate along the shorter arc, starting from the
    earlier key (a query on a key after the first gets the arc that ends there, as scipy's `Slerp`).

    Raises:
        ValueError: fewer than 2 keys, `times` not strictly increasing, or a query outside them.
    """
    t = np.asarray(times, dtype=np.float64)
    s = np.asarray(query, dtype=np.float64)
    q = normalized(keys)
    if len(t) < 2 or len(q) != len(t):
        raise ValueError(f"slerp needs 2 keys or more, a time each: got {len(q)} keys, {len(t)} times")
    if np.any(np.diff(t) <= 0):
        raise ValueError("slerp's key times must be strictly increasing")
    if s.size and (s.min() < t[0] or s.max() > t[-1]):
        raise ValueError(f"slerp's queries must lie within the key times {t[0]}..{t[-1]}")
    start = np.clip(np.searchsorted(t, s) - 1, 0, len(t) - 2)
    alpha = (s - t[start]) / (t[start + 1] - t[start])
    delta = multiply(conjugate(q[:-1]), q[1:])  # each key to the next, in the earlier key's frame
    delta[delta[:, 3] < 0] *= -1  # the shorter arc
    sin_half = np.linalg.norm(delta[:, :3], axis=1)
    half_angle = np.arctan2(sin_half, delta[:, 3])
    turning = sin_half[:, None] > 0
    axis = np.divide(delta[:, :3], sin_half[:, None], out=np.zeros_like(delta[:, :3]), where=turning)
    part = half_angle[start] * alpha
    turn = np.concatenate([axis[start] * np.sin(part)[:, None], np.cos(part)[:, None]], axis=1)
    return multiply(q[start], turn)
