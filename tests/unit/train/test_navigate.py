"""Off-grid navigation (`probe`, `navigate`): the sweep geometry, moves from the continuous pose, the oracle's
success with no positioning noise, the records the grid's metrics read, and observations an agent gets."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt
import pandas as pd
import pytest
import torch

from sacrum_data.synth.scene import GOAL_FRACTION, subject_scene
from sacrum_train.env import Action, Observation
from sacrum_train.errors import TrainConfigError
from sacrum_train.evaluate import ObservationSpec
from sacrum_train.metrics import RECORD_COLUMNS, metrics_from_records
from sacrum_train.navigate import (
    EXTRA_COLUMNS,
    NavigateSettings,
    ProbePolicy,
    agent_policy,
    navigate_subject,
    oracle_policy,
    parse_path,
)
from sacrum_train.probe import ProbeConfig, ProbeState, ProbeSubject, move_probe, oracle_action

PRESET, SEED = "tiny", 1


@pytest.fixture(scope="module")
def subjects() -> list[ProbeSubject]:
    """S01 and S02 of `sacrum-data synth --preset tiny --seed 1` (the demo cohort)."""
    return [ProbeSubject.draw(PRESET, SEED, i) for i in (0, 1)]


def test_the_grid_is_the_sweep_plans(subjects: list[ProbeSubject]) -> None:
    subject = subjects[0]
    plan, g = subject.scene.plan, subject.geometry
    rows = [g.to_mm(r, 0.0)[0] for r in range(g.rows)]
    assert np.allclose(rows, plan.x_mm, atol=1.5)  # the sweeps' lateral jitter is 0.3 mm
    length = float(np.mean(np.abs(plan.y_end_mm - plan.y_start_mm)))
    assert abs(g.col_step_mm) == pytest.approx(length / 15)
    assert g.to_mm(0.0, -0.5)[1] == pytest.approx(float(np.mean(np.minimum(plan.y_start_mm, plan.y_end_mm))))
    assert g.bin_of(*g.to_mm(3.4, 7.6)) == (3, 8)
    assert g.bin_of(*g.to_mm(-3.0, 20.0)) == (0, 14)


def test_the_scene_is_the_synth_subject() -> None:
    """The same (preset, seed, index) draws the same subject, and another index another one."""
    a, b, c = subject_scene(PRESET, SEED, 0), subject_scene(PRESET, SEED, 0), subject_scene(PRESET, SEED, 1)
    assert np.array_equal(a.plan.x_mm, b.plan.x_mm)
    assert not np.array_equal(a.plan.x_mm, c.plan.x_mm)
    image_a, _ = a.renderer.render(0.0, 10.0, 0.0, frame_key=3)
    image_b, _ = b.renderer.render(0.0, 10.0, 0.0, frame_key=3)
    assert np.array_equal(image_a, image_b)


def test_a_move_goes_from_the_current_pose(subjects: list[ProbeSubject]) -> None:
    subject = subjects[0]
    g = subject.geometry
    x, y = g.to_mm(5.3, 7.2)
    state = ProbeState(x, y)
    quiet = ProbeConfig()
    assert not move_probe(subject, state, Action.DOWN, quiet, np.zeros(3))
    assert (state.x_mm, state.y_mm) == pytest.approx((x + g.row_step_mm, y))
    assert not move_probe(subject, state, Action.RIGHT, quiet, np.zeros(3))
    assert (state.x_mm, state.y_mm) == pytest.approx((x + g.row_step_mm, y + g.col_step_mm))
    noisy = ProbeConfig(noise_mm=2.0, noise_deg=3.0)
    move_probe(subject, state, Action.LEFT, noisy, np.array([1.0, -0.5, 1.0]))
    assert (state.x_mm, state.y_mm) == pytest.approx((x + g.row_step_mm + 2.0, y - 1.0))
    assert state.yaw_rad == pytest.approx(math.radians(3.0))
    edge = ProbeState(*g.to_mm(0.2, 7.0))
    assert move_probe(subject, edge, Action.UP, noisy, np.ones(3))  # refused at the border: stays
    assert (edge.x_mm, edge.y_mm) == pytest.approx(g.to_mm(0.2, 7.0))


def test_patient_drift_moves_the_anatomy_under_the_probe(subjects: list[ProbeSubject]) -> None:
    subject = subjects[0]
    state = ProbeState(*subject.geometry.to_mm(5.0, 5.0), drift_angle_rad=0.0)
    before = state.patient_xy
    move_probe(subject, state, Action.STOP, ProbeConfig(drift_mm=1.5), np.zeros(3))
    assert state.patient_xy == pytest.approx((before[0] - 1.5, before[1]))


def test_moves_to_sacrum_count_on_the_probes_lattice(subjects: list[ProbeSubject]) -> None:
    """Over the sacrum it is 0; from a far corner each oracle move takes one off, down to a stop."""
    subject = subjects[0]
    g, sacrum = subject.geometry, subject.sacrum
    ys, xs = np.nonzero(sacrum.f_sacrum >= 0.9)
    on = ProbeState(float(sacrum.x_mm[xs[len(xs) // 2]]), float(sacrum.y_mm[ys[len(ys) // 2]]))
    assert subject.moves_to_sacrum(on) == 0
    assert subject.over_sacrum(on)
    corner = max(
        ((0.1, 0.1), (0.1, 13.9), (9.9, 0.1), (9.9, 13.9)),
        key=lambda c: abs(c[1] - g.to_grid(on.x_mm, on.y_mm)[1]),
    )
    state = ProbeState(*g.to_mm(*corner))
    left = subject.moves_to_sacrum(state)
    assert left >= 3
    while (action := oracle_action(subject, state)) != Action.STOP:
        move_probe(subject, state, action, ProbeConfig(), np.zeros(3))
        assert subject.moves_to_sacrum(state) == left - 1
        left -= 1
    assert left == 0
    assert subject.over_sacrum(state)


def test_the_oracle_succeeds_from_99_percent_of_starts_without_noise(subjects: list[ProbeSubject]) -> None:
    records = [navigate_subject(oracle_policy(), s, ProbeConfig(), NavigateSettings()) for s in subjects]
    table = pd.concat(records, ignore_index=True)
    assert len(table) == 2 * 165
    _, summary = metrics_from_records(table)
    assert summary["reachability_mean"] >= 0.99
    assert summary["correctness_mean"] >= 0.99
    assert (table["end_f_sacrum"][table["success"]] >= GOAL_FRACTION).all()


def _scripted(*actions: Action) -> ProbePolicy:
    """A policy that knows no frames: the same actions in every run, then STOP."""
    steps: dict[int, int] = {}

    def act(
        obs: Observation | None, subject: ProbeSubject, states: Sequence[ProbeState]
    ) -> npt.NDArray[np.int64]:
        out = []
        for state in states:
            step = steps[id(state)] = steps.get(id(state), -1) + 1
            out.append(int(actions[step]) if step < len(actions) else int(Action.STOP))
        return np.asarray(out, dtype=np.int64)

    return ProbePolicy(act, False)


def test_records_have_the_grid_columns_and_a_path(subjects: list[ProbeSubject]) -> None:
    subject, noisy = subjects[0], ProbeConfig(noise_mm=2.0)
    table = navigate_subject(_scripted(Action.DOWN, Action.RIGHT), subject, noisy, NavigateSettings(seed=3))
    assert list(table.columns) == [*RECORD_COLUMNS, *EXTRA_COLUMNS]
    assert (table["start_row"].value_counts() == 15).all()
    assert (table["actions"] == "1 3 4").all()
    run = table.iloc[40]
    path = parse_path(run["path_patient_mm"])
    assert len(path) == run["n_moves"] + 1 == 3
    assert path[0] == pytest.approx((run["start_x_mm"], run["start_y_mm"]), abs=0.06)
    assert len(run["visited"].split()) == len(path)
    again = navigate_subject(_scripted(Action.DOWN, Action.RIGHT), subject, noisy, NavigateSettings(seed=3))
    assert again.equals(table)
    quiet = navigate_subject(
        _scripted(Action.DOWN, Action.RIGHT), subject, ProbeConfig(), NavigateSettings(seed=3)
    )
    assert np.array_equal(quiet["start_x_mm"], table["start_x_mm"])  # the same starts at every noise level
    g = subject.geometry
    moved = quiet["border_bumps"] == 0
    assert np.allclose(quiet["end_x_mm"][moved], quiet["start_x_mm"][moved] + g.row_step_mm)
    assert np.allclose(quiet["end_y_mm"][moved], quiet["start_y_mm"][moved] + g.col_step_mm)
    error = np.hypot(table["end_x_mm"] - quiet["end_x_mm"], table["end_y_mm"] - quiet["end_y_mm"])[moved]
    assert 1.0 < float(error.mean()) < 6.0  # two moves of 2 mm per axis: about 2 * sqrt(2) * 1.25 mm


class _Recorder:
    """A policy that records its observations: RIGHT twice, then STOP."""

    def __init__(self) -> None:
        self.seen: list[Observation] = []

    def __call__(self, obs: Observation) -> torch.Tensor:
        self.seen.append(obs)
        step = len(self.seen)
        return torch.full((len(obs.frames),), Action.RIGHT if step <= 2 else Action.STOP, dtype=torch.int64)


def test_an_agent_sees_rendered_frames_and_its_last_actions(subjects: list[ProbeSubject]) -> None:
    recorder = _Recorder()
    spec = ObservationSpec(frame_history=3, action_memory=5, n_actions=5)
    config = ProbeConfig(image_size=(24, 20))
    table = navigate_subject(agent_policy(recorder, spec), subjects[0], config, NavigateSettings())
    first, third = recorder.seen[0], recorder.seen[2]
    assert first.frames.shape == (165, 3, 24, 20)
    assert first.frames.dtype == torch.uint8
    assert first.actions.shape == (165, 25)
    assert float(first.actions.sum()) == 0.0
    assert third.actions[0, Action.RIGHT] == 1.0
    assert third.actions[0, 5 + Action.RIGHT] == 1.0
    assert float(third.actions[0, 10:].sum()) == 0.0
    assert not torch.equal(third.frames[:, 0], first.frames[:, 0])
    assert (table["actions"] == "3 3 4").sum() + table["border_bumps"].gt(0).sum() >= 165
    assert table["stopped"].all()


def test_a_policy_that_stops_at_once_succeeds_where_the_start_is_over_the_sacrum(
    subjects: list[ProbeSubject],
) -> None:
    def stop(
        obs: Observation | None, subject: ProbeSubject, states: Sequence[ProbeState]
    ) -> npt.NDArray[np.int64]:
        return np.full(len(states), int(Action.STOP), dtype=np.int64)

    subject = subjects[1]
    table = navigate_subject(ProbePolicy(stop, False), subject, ProbeConfig(), NavigateSettings())
    over = [
        subject.over_sacrum(ProbeState(x, y))
        for x, y in zip(table["start_x_mm"], table["start_y_mm"], strict=True)
    ]
    assert table["success"].tolist() == over
    assert 0 < sum(over) < len(over)
    assert (table["n_actions_taken"] == 1).all()


def test_bad_settings_and_bad_actions_are_refused(subjects: list[ProbeSubject]) -> None:
    with pytest.raises(TrainConfigError, match="noise_mm must be >= 0"):
        ProbeConfig(noise_mm=-1.0)
    with pytest.raises(TrainConfigError, match="max_actions and starts_per_bin"):
        NavigateSettings(max_actions=0)

    def wrong(
        obs: Observation | None, subject: ProbeSubject, states: Sequence[ProbeState]
    ) -> npt.NDArray[np.int64]:
        return np.full(len(states), 7, dtype=np.int64)

    with pytest.raises(TrainConfigError, match=r"actions in 0\.\.4"):
        navigate_subject(ProbePolicy(wrong, False), subjects[0], ProbeConfig(), NavigateSettings())
