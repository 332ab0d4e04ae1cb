"""The robot's scan trajectory: sweeps, pauses and transits as a robot would run them."""

import numpy as np
import pytest

from sacrum_data.synth.presets import PresetName, get_preset
from sacrum_data.synth.trajectory import PhaseKind, build_trajectory, draw_sweep_plan


@pytest.mark.parametrize("name", list(PresetName))
def test_plan_has_eleven_parallel_sweeps_two_cm_apart(name: PresetName) -> None:
    preset = get_preset(name.value)
    plan = draw_sweep_plan(np.random.default_rng(3), preset)
    assert plan.n_sweeps == 11
    spacing = np.abs(np.diff(plan.x_mm))
    assert spacing == pytest.approx(np.full(10, 20.0), abs=2.0)
    assert np.all(np.abs(plan.y_end_mm - plan.y_start_mm) >= preset.sweep_length_mm[0] - 4 * 5.0)
    assert plan.y_start_mm[0] < plan.y_end_mm[0]  # the first sweep starts at the caudal end


def test_phases_are_contiguous_and_sweeps_are_in_contact() -> None:
    preset = get_preset("hard")
    trajectory = build_trajectory(draw_sweep_plan(np.random.default_rng(1), preset), preset)
    for a, b in zip(trajectory.phases, trajectory.phases[1:], strict=False):
        assert b.t_start_s == pytest.approx(a.t_start_s + a.duration_s)
        assert b.start == pytest.approx(a.end)
    sweeps = [p for p in trajectory.phases if p.kind == PhaseKind.SWEEP]
    assert [p.sweep for p in sweeps] == list(range(11))
    assert trajectory.phases[1].kind == PhaseKind.SETTLE
    t = np.linspace(0, trajectory.duration_s, 20000)
    s = trajectory.sample(t)
    assert np.all(s.contact[s.in_sweep_motion] == 1.0)
    assert np.all(s.lift_mm[s.sweep >= 0] == 0.0)
    assert s.lift_mm.max() == pytest.approx(preset.lift_mm)


def test_sweep_speed_follows_the_plan_with_a_trapezoidal_profile() -> None:
    preset = get_preset("easy")
    plan = draw_sweep_plan(np.random.default_rng(5), preset)
    trajectory = build_trajectory(plan, preset)
    sweep = next(p for p in trajectory.phases if p.kind == PhaseKind.SWEEP)
    t = np.linspace(sweep.t_start_s, sweep.t_start_s + sweep.duration_s, 2001)
    y = trajectory.sample(t).y_mm
    speed = np.abs(np.diff(y) / np.diff(t))
    assert speed.max() == pytest.approx(plan.speed_mm_s[0], rel=0.01)
    assert speed[:5].max() < 0.2 * plan.speed_mm_s[0]
    assert abs(y[-1] - y[0]) == pytest.approx(abs(plan.y_end_mm[0] - plan.y_start_mm[0]))


def test_serpentine_plans_alternate_direction() -> None:
    preset = get_preset("extreme")
    directions = set()
    for seed in range(20):
        plan = draw_sweep_plan(np.random.default_rng(seed), preset)
        signs = np.sign(plan.y_end_mm - plan.y_start_mm)
        directions.add(tuple(signs.astype(int)))
    assert (1,) * 11 in directions
    assert tuple((-1) ** i for i in range(11)) in directions


def test_unknown_preset_names_the_choices() -> None:
    from sacrum_data.errors import ConfigError

    with pytest.raises(
        ConfigError, match="Unknown preset 'medium'; choose one of: tiny, easy, paper, hard, extreme"
    ):
        get_preset("medium")


def test_paper_records_as_hard_does_and_hard_keeps_the_uncalibrated_shapes() -> None:
    import dataclasses

    from sacrum_data.synth.subject_params import SignatureRanges

    paper, hard = get_preset("paper"), get_preset("hard")
    calibrated = {"name", "anatomy_variability", "imaging_variability", "lstv_probability", "signatures"}
    assert {k: v for k, v in dataclasses.asdict(paper).items() if k not in calibrated} == {
        k: v for k, v in dataclasses.asdict(hard).items() if k not in calibrated
    }
    assert (hard.anatomy_variability, hard.imaging_variability) == (1.0, 1.0)
    assert (hard.lstv_probability, hard.signatures) == (0.12, SignatureRanges())
    assert paper.anatomy_variability < paper.imaging_variability < hard.imaging_variability
