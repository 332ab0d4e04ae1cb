"""sacrum_data.quaternions beside scipy's Rotation and Slerp, whose conventions it follows."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

from sacrum_data import quaternions


def _random_quats(rng: np.random.Generator, n: int) -> np.ndarray:
    """Unnormalised quaternions of both signs, some of them near identity and near a half turn."""
    quat = rng.normal(size=(n, 4)) * rng.uniform(0.2, 5.0, size=(n, 1))
    quat[: n // 8] = np.array([0, 0, 0, 1]) + rng.normal(scale=1e-9, size=(n // 8, 4))
    quat[n // 8 : n // 4, 3] = rng.normal(scale=1e-9, size=n // 4 - n // 8)
    return quat


def test_products_rotations_and_inverses_are_scipys() -> None:
    rng = np.random.default_rng(0)
    p, q = _random_quats(rng, 400), _random_quats(rng, 400)
    vectors = rng.normal(size=(400, 3)) * 100
    unit_p, unit_q = quaternions.normalized(p), quaternions.normalized(q)
    np.testing.assert_allclose(unit_p, Rotation.from_quat(p).as_quat(), atol=1e-15)
    product = quaternions.multiply(unit_p, unit_q)
    np.testing.assert_allclose(product, (Rotation.from_quat(p) * Rotation.from_quat(q)).as_quat(), atol=1e-14)
    np.testing.assert_allclose(
        quaternions.rotate(unit_p, vectors), Rotation.from_quat(p).apply(vectors), atol=1e-12
    )
    one_vector = quaternions.rotate(unit_p, vectors[0])  # broadcast, as a rigid edge's translation
    np.testing.assert_allclose(one_vector, Rotation.from_quat(p).apply(vectors[0]), atol=1e-12)
    identity = quaternions.multiply(quaternions.conjugate(unit_p), unit_p)
    np.testing.assert_allclose(np.abs(identity[:, 3]), 1.0, atol=1e-14)


def test_matrices_read_as_scipy_reads_them_sign_included() -> None:
    rng = np.random.default_rng(1)
    rotations = Rotation.from_quat(_random_quats(rng, 400))
    # every branch: the trace leads, or x, y or z (half turns about each axis among them)
    half_turns = Rotation.from_rotvec(np.pi * np.eye(3) * 0.999)
    matrices = np.concatenate([rotations.as_matrix(), half_turns.as_matrix()])
    expected = Rotation.from_matrix(matrices).as_quat()
    np.testing.assert_allclose(quaternions.from_matrix(matrices), expected, atol=1e-14)
    assert quaternions.from_matrix(np.empty((0, 3, 3))).shape == (0, 4)


@pytest.mark.parametrize("step", [1e-3, 0.3, 2.5])  # radians per key: tiny, ordinary, past a half turn's sign
def test_slerp_is_scipys_between_keys_on_keys_and_at_the_ends(step: float) -> None:
    rng = np.random.default_rng(2)
    n = 60
    axis = rng.normal(size=(n, 3))
    turns = Rotation.from_rotvec(axis / np.linalg.norm(axis, axis=1, keepdims=True) * step)
    keys = np.empty((n, 4))
    current = Rotation.from_quat(rng.normal(size=4))
    for i in range(n):
        keys[i] = current.as_quat() * (-1 if rng.random() < 0.5 else 1)  # both signs of one rotation
        current = turns[i] * current
    keys[5] = keys[4]  # a robot that holds still between two samples
    times = np.cumsum(rng.uniform(0.5, 2.0, size=n))
    query = np.concatenate([rng.uniform(times[0], times[-1], size=500), times, [times[0], times[-1]]])
    expected = Slerp(times, Rotation.from_quat(keys))(query).as_quat()
    np.testing.assert_allclose(quaternions.slerp(times, keys, query), expected, atol=1e-12)


def test_what_no_rotation_can_be_read_from_is_refused() -> None:
    with pytest.raises(ValueError, match="zero norm"):
        quaternions.normalized([[0, 0, 0, 1], [0, 0, 0, 0]])
    keys = np.tile([0.0, 0.0, 0.0, 1.0], (3, 1))
    with pytest.raises(ValueError, match="2 keys or more"):
        quaternions.slerp([0.0], keys[:1], [0.0])
    with pytest.raises(ValueError, match="strictly increasing"):
        quaternions.slerp([0.0, 1.0, 1.0], keys, [0.5])
    with pytest.raises(ValueError, match="within the key times"):
        quaternions.slerp([0.0, 1.0, 2.0], keys, [2.5])
