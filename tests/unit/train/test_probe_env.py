"""`SacrumProbe-v0`: Gymnasium's env checker, seeds, placement, the grid's events off the grid, 4 actions."""

from __future__ import annotations

import warnings
from typing import Any

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from sacrum_train.env import Action, EnvConfig
from sacrum_train.errors import TrainConfigError
from sacrum_train.gym import PROBE_ENV_ID
from sacrum_train.probe import ProbeConfig, ProbeState, ProbeSubject
from sacrum_train.probe_env import SacrumProbeEnv

SMALL = ProbeConfig(image_size=(24, 16))
CONFIGS = {
    "v-dqn": EnvConfig(),
    "m-dqn": EnvConfig(frame_history=3, action_memory=5),
    "ms-dqn": EnvConfig(n_actions=4, frame_history=3, action_memory=5),
}


@pytest.fixture(scope="module")
def subject() -> ProbeSubject:
    """S01 of `sacrum-data synth --preset tiny --seed 1`."""
    return ProbeSubject.draw("tiny", 1, 0)


def _over_sacrum_uv(subject: ProbeSubject) -> tuple[float, float]:
    """Grid coordinates of a point well inside the sacrum."""
    sacrum = subject.sacrum
    ys, xs = np.nonzero(sacrum.f_sacrum >= 0.9)
    x, y = float(sacrum.x_mm[xs[len(xs) // 2]]), float(sacrum.y_mm[ys[len(ys) // 2]])
    return subject.geometry.to_grid(x, y)


@pytest.mark.parametrize("name", list(CONFIGS))
def test_gymnasium_checker_passes_without_warnings(subject: ProbeSubject, name: str) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(
            SacrumProbeEnv(subjects=[subject], probe=SMALL, config=CONFIGS[name]), skip_render_check=True
        )
    made = gymnasium.make(PROBE_ENV_ID, subjects=[subject], probe=SMALL, render_mode="rgb_array")
    check_env(made.unwrapped)


def test_spaces_follow_the_configs(subject: ProbeSubject) -> None:
    env = SacrumProbeEnv(subjects=[subject], probe=SMALL, config=CONFIGS["ms-dqn"])
    assert env.action_space == gymnasium.spaces.Discrete(4)
    obs, _ = env.reset(seed=0)
    assert obs["frames"].shape == (3, 24, 16)
    assert obs["actions"].shape == (20,)
    native = SacrumProbeEnv(subjects=[subject], probe=ProbeConfig(image_size=None))
    assert native.observation_space["frames"].shape == (1, 96, 64)  # the tiny preset's image


def _rollout(env: SacrumProbeEnv, seed: int) -> list[Any]:
    obs, info = env.reset(seed=seed)
    out = [obs["frames"], info["pose_mm"]]
    for action in (Action.RIGHT, Action.DOWN, Action.LEFT):
        obs, reward, *_, info = env.step(action)
        out += [obs["frames"], info["pose_mm"], reward]
    return out


def test_a_seed_fixes_the_episode(subject: ProbeSubject) -> None:
    env = SacrumProbeEnv(
        subjects=[subject], probe=ProbeConfig(noise_mm=2.0, noise_deg=2.0, image_size=(24, 16))
    )
    a, b, c = _rollout(env, 5), _rollout(env, 5), _rollout(env, 6)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert not np.array_equal(a[1], c[1])


def test_a_move_goes_one_segment_from_the_pose_and_the_border_refuses(subject: ProbeSubject) -> None:
    env = SacrumProbeEnv(subjects=[subject], probe=SMALL)
    g = subject.geometry
    _, info = env.reset(seed=0, options={"start": (0.2, 4.3)})
    assert info["pose_mm"] == pytest.approx(g.to_mm(0.2, 4.3))
    assert info["bin"] == (0, 4)
    _, reward, terminated, _, info = env.step(Action.RIGHT)
    assert info["pose_mm"] == pytest.approx(g.to_mm(0.2, 5.3))
    assert info["event"] in ("closer", "further")
    _, reward, terminated, _, info = env.step(Action.UP)
    assert (info["event"], reward, terminated) == ("border", -0.1, False)
    assert info["pose_mm"] == pytest.approx(g.to_mm(0.2, 5.3))


def test_stops_are_scored_by_the_truth(subject: ProbeSubject) -> None:
    env = SacrumProbeEnv(subjects=[subject], probe=SMALL)
    env.reset(seed=0, options={"start": _over_sacrum_uv(subject)})
    *_, reward, terminated, _, info = env.step(Action.STOP)
    assert (info["event"], reward, terminated, info["is_success"]) == ("stop_correct", 1.0, True, True)
    assert info["f_sacrum"] >= 0.25
    with pytest.raises(TrainConfigError, match="episode has ended"):
        env.step(Action.UP)
    env.reset(seed=0, options={"start": (0.0, 14.0)})
    *_, reward, terminated, _, info = env.step(Action.STOP)
    assert (info["event"], reward, terminated, info["is_success"]) == ("stop_incorrect", -0.25, True, False)


def test_closer_means_fewer_moves_to_the_sacrum(subject: ProbeSubject) -> None:
    env = SacrumProbeEnv(subjects=[subject], probe=SMALL)
    u, v = _over_sacrum_uv(subject)
    far = (u, 13.5 if v < 7 else 0.5)
    env.reset(seed=0, options={"start": far})
    toward = Action.LEFT if v < 7 else Action.RIGHT
    *_, reward, _, _, info = env.step(toward)
    assert (info["event"], reward) == ("closer", 0.05)
    *_, reward, _, _, info = env.step(Action.RIGHT if toward == Action.LEFT else Action.LEFT)
    assert (info["event"], reward) == ("further", -0.1)


def test_four_actions_end_on_reaching_the_sacrum(subject: ProbeSubject) -> None:
    env = SacrumProbeEnv(subjects=[subject], probe=SMALL, config=CONFIGS["ms-dqn"])
    u, v = _over_sacrum_uv(subject)
    env.reset(seed=0, options={"start": (u, v - 1.0 if v >= 1 else v + 1.0)})
    step = Action.RIGHT if v >= 1 else Action.LEFT
    *_, terminated, _, info = env.step(step)
    assert subject.over_sacrum(ProbeState(*info["pose_mm"])) == terminated == info["is_success"]
    assert terminated


def test_the_step_limit_truncates(subject: ProbeSubject) -> None:
    env = SacrumProbeEnv(subjects=[subject], probe=SMALL, config=EnvConfig(max_steps=2))
    env.reset(seed=0, options={"start": (0.0, 14.0)})
    assert env.step(Action.UP)[3] is False
    _, _, terminated, truncated, _ = env.step(Action.UP)
    assert (terminated, truncated) == (False, True)


def test_bad_options_are_all_named(subject: ProbeSubject) -> None:
    env = SacrumProbeEnv(subjects=[subject], probe=SMALL)
    with pytest.raises(
        TrainConfigError, match=r"unknown options \['bin'\].*subject 'S09'.*outside the scanned"
    ):
        env.reset(options={"bin": 3, "subject": "S09", "start": (20.0, 0.0)})
    env.reset(seed=0)
    with pytest.raises(TrainConfigError, match="not in Discrete"):
        env.step(7)


def test_rgb_array_renders_the_current_frame(subject: ProbeSubject) -> None:
    env = SacrumProbeEnv(subjects=[subject], probe=SMALL, render_mode="rgb_array")
    obs, _ = env.reset(seed=1)
    picture = env.render()
    assert picture is not None
    assert picture.shape == (24, 16, 3)
    assert np.array_equal(picture[:, :, 1], obs["frames"][0])
