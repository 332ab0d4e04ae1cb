"""Subject parameters and the anatomy maps: distributions, determinism, coverage and geometry."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from sacrum_data.synth.anatomy import (
    LEVEL_SACRUM,
    Anatomy,
    BoneKind,
    LstvKind,
    SubjectParams,
    build_anatomy,
    draw_subject,
    name_level,
)


def _typical(seed: int = 3) -> SubjectParams:
    params = draw_subject(np.random.default_rng(seed), variability=0.3, lstv_probability=0.0)
    return dataclasses.replace(params, spine_offset_mm=0.0, spine_angle_deg=0.0, scoliosis_mm=0.0)


@pytest.fixture(scope="module")
def anatomy() -> Anatomy:
    return build_anatomy(_typical())


def test_draw_subject_is_deterministic_and_json_ready() -> None:
    a = draw_subject(np.random.default_rng(7), variability=1.0, lstv_probability=0.12)
    b = draw_subject(np.random.default_rng(7), variability=1.0, lstv_probability=0.12)
    assert a == b
    fields = dataclasses.asdict(a)
    assert all(type(v) in (float, int, str) for v in fields.values())
    assert json.loads(json.dumps(fields)) == fields


def test_variability_scales_the_spread() -> None:
    def spread(variability: float, name: str) -> float:
        rng = np.random.default_rng(11)
        draws = [draw_subject(rng, variability=variability, lstv_probability=0.0) for _ in range(150)]
        return float(np.std([getattr(d, name) for d in draws]))

    for name in ("bmi", "spine_offset_mm", "sacrum_inclination_deg", "psis_offset_mm"):
        easy, paper, hard = spread(0.3, name), spread(1.0, name), spread(1.5, name)
        assert easy < 0.5 * paper
        assert paper < hard


@pytest.mark.parametrize(("probability", "expect_any"), [(0.0, False), (1.0, True)])
def test_lstv_probability(probability: float, expect_any: bool) -> None:
    rng = np.random.default_rng(5)
    kinds = {draw_subject(rng, variability=1.0, lstv_probability=probability).lstv for _ in range(40)}
    assert (kinds != {LstvKind.NONE}) is expect_any
    assert kinds <= {k.value for k in LstvKind}


def test_maps_cover_the_sweeps_and_agree(anatomy: Anatomy) -> None:
    h, w = anatomy.bone_kind.shape
    assert anatomy.origin_x_mm <= -130.0
    assert anatomy.origin_x_mm + (w - 1) * anatomy.texel_mm >= 130.0
    assert anatomy.origin_y_mm <= -135.0
    assert anatomy.origin_y_mm + (h - 1) * anatomy.texel_mm >= 205.0
    for m in (anatomy.bone_depth_mm, anatomy.cos_incidence, anatomy.fat_mm, anatomy.skin_map_mm):
        assert m.shape == (h, w)
        assert m.dtype == np.float32
    assert anatomy.bone_kind.dtype == np.uint8
    assert anatomy.level.dtype == np.int8
    none = anatomy.bone_kind == BoneKind.NONE
    assert np.all(np.isinf(anatomy.bone_depth_mm[none]))
    assert np.all(np.isfinite(anatomy.bone_depth_mm[~none]))
    assert np.all((anatomy.cos_incidence > 0.0) & (anatomy.cos_incidence <= 1.0))


def test_build_is_deterministic(anatomy: Anatomy) -> None:
    again = build_anatomy(anatomy.params)
    assert np.array_equal(again.bone_depth_mm, anatomy.bone_depth_mm)
    assert np.array_equal(again.stack, anatomy.stack)


def test_landmarks_of_a_typical_subject(anatomy: Anatomy) -> None:
    x = np.array([0.0, 15.0, -80.0, 80.0, 110.0, 0.0])
    y = np.array([-30.0, -40.0, -40.0, -40.0, 130.0, -150.0])
    s = anatomy.sample(x, y)
    assert list(s.bone_kind) == [BoneKind.SACRUM] * 2 + [BoneKind.ILIUM] * 2 + [BoneKind.NONE] * 2
    assert np.all((s.bone_depth_mm[:4] > 10.0) & (s.bone_depth_mm[:4] < 67.0))
    assert s.level[0] == LEVEL_SACRUM
    assert name_level(int(s.level[0])) == "S"
    # The spine band is labelled by level from L5 (just cranial to Y = 0) to L1.
    levels = anatomy.sample(np.zeros(5), np.array([15.0, 50.0, 90.0, 125.0, 160.0])).level
    assert [name_level(int(v)) for v in levels] == ["L5", "L4", "L3", "L2", "L1"]


def test_sample_matches_maps_at_texel_centres(anatomy: Anatomy) -> None:
    rows, cols = np.array([300, 420, 500]), np.array([270, 200, 350])
    x = anatomy.origin_x_mm + cols * anatomy.texel_mm
    y = anatomy.origin_y_mm + rows * anatomy.texel_mm
    s = anatomy.sample(x, y)
    assert s.bone_depth_mm == pytest.approx(anatomy.bone_depth_mm[rows, cols])
    assert s.fat_mm == pytest.approx(anatomy.fat_mm[rows, cols])
    assert np.array_equal(s.bone_kind, anatomy.bone_kind[rows, cols])


def test_skin_surface_shape(anatomy: Anatomy) -> None:
    across = anatomy.skin_height_mm(np.array([-100.0, 0.0, 100.0]), np.full(3, 60.0))
    assert across[1] > across[0] + 10.0
    assert across[1] > across[2] + 10.0
    along = anatomy.skin_height_mm(np.full(3, 60.0), np.array([-130.0, 0.0, 90.0]))
    assert along[0] > along[1] > along[2]  # buttock bulge caudally, lumbar hollow cranially
    assert anatomy.skin_height_mm(np.zeros((2, 3)), np.zeros((2, 3))).shape == (2, 3)


def test_bmi_pushes_bone_deeper() -> None:
    base = _typical()
    thin = build_anatomy(dataclasses.replace(base, bmi=19.0, fat_mm=5.0))
    obese = build_anatomy(dataclasses.replace(base, bmi=36.0, fat_mm=22.0))
    x, y = np.array([0.0, 20.0, 80.0]), np.array([-30.0, 60.0, -40.0])
    assert np.all(obese.sample(x, y).bone_depth_mm > thin.sample(x, y).bone_depth_mm + 12.0)


@pytest.mark.parametrize("lstv", [LstvKind.SACRALISED_L5, LstvKind.LUMBARISED_S1])
def test_lstv_changes_the_lumbosacral_junction(anatomy: Anatomy, lstv: LstvKind) -> None:
    variant = build_anatomy(dataclasses.replace(anatomy.params, lstv=str(lstv)))
    band = np.s_[int((-40 - anatomy.origin_y_mm) / 0.5) : int((40 - anatomy.origin_y_mm) / 0.5), 250:290]
    assert not np.array_equal(variant.bone_depth_mm[band], anatomy.bone_depth_mm[band])


def test_free_bone_ends_curve_down(anatomy: Anatomy) -> None:
    """Bone plates end in an edge rounded over a few mm, not in a cliff or a flat plate."""
    depth = anatomy.bone_depth_mm
    bone = np.isfinite(depth)
    # Last bone texels before soft tissue (towards +X), with bone 2 mm further inside the same plate.
    rows, cols = np.nonzero(bone[:, 4:-1] & ~bone[:, 5:] & bone[:, :-5])
    edge = cols + 4
    drop_edge = depth[rows, edge] - depth[rows, edge - 4]
    drop_1mm = depth[rows, edge - 2] - depth[rows, edge - 4]
    assert rows.size > 100
    assert 1.0 < float(np.median(drop_edge)) < 10.0
    assert float(np.median(drop_1mm)) > 0.1
