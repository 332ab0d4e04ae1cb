"""`SacrumProbe-v0`: a Gymnasium environment of the simulated probe over synthetic subjects, off the grid.

The grid environment's actions, rewards and episode rules (`env.EnvConfig`, `env.Event`) on a continuous
pose: a move goes one sweep spacing across or one segment along from where the probe is, with the noise
and drift of `probe.ProbeConfig`, and the frame is rendered there (`probe` says how). For agents trained
off the grid:

    env = SacrumProbeEnv(preset="tiny", synth_seed=1, subjects=(0, 1), probe=ProbeConfig(noise_mm=2.0))
    obs, info = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(Action.RIGHT)

or `gymnasium.make("SacrumProbe-v0", preset="tiny", ...)` once `sacrum_train.gym` is imported.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any, SupportsInt

import gymnasium
import numpy as np
import numpy.typing as npt
from gymnasium import spaces

from sacrum_train.env import Action, EnvConfig, Event
from sacrum_train.errors import TrainConfigError
from sacrum_train.gym import step_index, subject_option
from sacrum_train.probe import ProbeConfig, ProbeState, ProbeSubject, move_probe

_OPTIONS = ("subject", "start")

ObsDict = dict[str, Any]  # str -> numpy array, as `gym.SacrumNavEnv`'s


class SacrumProbeEnv(gymnasium.Env[ObsDict, np.int64]):
    """One off-grid navigation episode at a time, with Gymnasium's API.

    Observations are `gym.SacrumNavEnv`'s: `frames` uint8 [frame_history, H, W] (the current pose's frame
    first, then those shown before) and `actions` float32 [action_memory * n_actions]. Actions are
    `Action` values below `n_actions`.

    A reset draws a subject (from `subjects`), a start pose uniform over the scanned area, the patient's
    drift direction and the start's frames, all from `self.np_random`, so `reset(seed=s)` fixes the
    episode. A stop (or, with 4 actions, a step that ends over the sacrum) is `terminated`, as on the grid;
    the step limit (`config.max_steps`) is `truncated`, unless `config.time_limit_terminal`.

    Info: `subject`, `pose_mm` (scan frame X, Y), `patient_mm` (renderer frame), `bin` (row, col) and
    `f_sacrum` after every reset and step; after a step also `event` (the `Event` name, lower case) and
    `is_success`.
    """

    # gymnasium.Env declares metadata as a plain attribute, so ClassVar would not type-check.
    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 4}  # noqa: RUF012
    observation_space: spaces.Dict
    action_space: spaces.Discrete

    def __init__(
        self,
        preset: str = "tiny",
        synth_seed: int = 0,
        subjects: Sequence[int | ProbeSubject] = (0,),
        probe: ProbeConfig | None = None,
        config: EnvConfig | None = None,
        render_mode: str | None = None,
    ) -> None:
        """Args:
        preset: the cohort's preset (`sacrum-data synth --preset`).
        synth_seed: the cohort's seed.
        subjects: cohort indices (0 = S01) or subjects already drawn (`ProbeSubject`, reused as they are).
        probe: noise, drift, frames per pose and image size; default `ProbeConfig()` (64 x 64, no noise).
        config: episode rules; default `EnvConfig()`.
        render_mode: None or "rgb_array" (the current frame, gray as RGB).

        Raises:
            TrainConfigError: no subject, or an unknown render mode.
            ConfigError: an unknown preset.
        """
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise TrainConfigError(f"Render mode {render_mode!r} is not supported; use None or 'rgb_array'.")
        if not subjects:
            raise TrainConfigError("SacrumProbe-v0 needs at least one subject.")
        self.probe = probe if probe is not None else ProbeConfig()
        self.config = config if config is not None else EnvConfig()
        self.render_mode = render_mode
        self.subjects = [
            s if isinstance(s, ProbeSubject) else ProbeSubject.draw(preset, synth_seed, int(s))
            for s in subjects
        ]
        height, width = self.probe.image_size or self.subjects[0].scene.preset.image_shape_px
        n_actions = self.config.n_actions
        self.action_space = spaces.Discrete(n_actions)
        self.observation_space = spaces.Dict(
            {
                "frames": spaces.Box(0, 255, (self.config.frame_history, height, width), np.uint8),
                "actions": spaces.Box(0.0, 1.0, (self.config.action_memory * n_actions,), np.float32),
            }
        )
        rewards = self.config.rewards
        self._rewards = {
            Event.CLOSER: rewards.closer,
            Event.FURTHER: rewards.further,
            Event.BORDER: rewards.border,
            Event.STOP_CORRECT: rewards.stop_correct,
            Event.STOP_INCORRECT: rewards.stop_incorrect,
        }
        self._subject = self.subjects[0]
        self._state = ProbeState(0.0, 0.0)
        self._frames: list[npt.NDArray[np.uint8]] = []
        self._memory: list[int] = []
        self._steps = 0
        self._ended = True

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[ObsDict, dict[str, Any]]:
        """Start an episode.

        Args:
            seed: seeds `self.np_random`, from which the episode's draws follow.
            options: `subject` (an index into `subjects` or an id) and `start` ((u, v) grid coordinates:
                row and column, bin centres at whole numbers); what is not given is drawn.

        Raises:
            TrainConfigError: unknown options or values out of range (all of them named).
        """
        subject, start = self._placement(options or {})
        super().reset(seed=seed)
        rng = self.np_random
        drawn = int(rng.integers(len(self.subjects)))
        self._subject = self.subjects[drawn if subject is None else subject]
        g = self._subject.geometry
        u, v = rng.uniform(-0.5, g.rows - 0.5), rng.uniform(-0.5, g.cols - 0.5)
        x, y = g.to_mm(*(start if start is not None else (u, v)))
        yaw = math.radians(self.probe.noise_deg) * float(rng.standard_normal())
        self._state = ProbeState(x, y, yaw, drift_angle_rad=float(rng.uniform(0.0, 2.0 * math.pi)))
        self._frames = [self._render() for _ in range(self.config.frame_history)]
        self._memory, self._steps, self._ended = [], 0, False
        return self._observation(), self._where()

    def step(self, action: SupportsInt) -> tuple[ObsDict, float, bool, bool, dict[str, Any]]:
        """Apply one action.

        Raises:
            TrainConfigError: the action is not in the action space, or the episode has ended.
        """
        index = step_index(action, self.config.n_actions, self._ended)
        subject, config = self._subject, self.config
        noise = self.np_random.standard_normal(3)
        if index == Action.STOP:
            event = Event.STOP_CORRECT if subject.over_sacrum(self._state) else Event.STOP_INCORRECT
        else:
            before = subject.moves_to_sacrum(self._state)
            if move_probe(subject, self._state, index, self.probe, noise):
                event = Event.BORDER
            else:
                event = Event.CLOSER if subject.moves_to_sacrum(self._state) < before else Event.FURTHER
            self._frames = [self._render(), *self._frames][: config.frame_history]
        self._memory = [index, *self._memory][: config.action_memory]
        success = event == Event.STOP_CORRECT
        if config.n_actions == 4:
            success = subject.over_sacrum(self._state)
        terminated = success or (config.end_on_incorrect_stop and event == Event.STOP_INCORRECT)
        self._steps += 1
        truncated = self._steps >= config.max_steps and not terminated
        if config.time_limit_terminal:
            terminated, truncated = terminated or truncated, False
        self._ended = terminated or truncated
        info = {"event": event.name.lower(), **self._where(), "is_success": bool(success)}
        return self._observation(), float(self._rewards[event]), bool(terminated), bool(truncated), info

    def render(self) -> npt.NDArray[np.uint8] | None:
        """uint8 [H, W, 3]: the current frame (render mode "rgb_array"); None without a render mode."""
        if self.render_mode is None or not self._frames:
            return None
        return np.repeat(self._frames[0][:, :, None], 3, axis=2)

    def _render(self) -> npt.NDArray[np.uint8]:
        rng = self.np_random
        slot, key = int(rng.integers(self.probe.frames_per_pose)), int(rng.integers(2**31))
        return self._subject.render(self._state, slot, key, self.probe)

    def _observation(self) -> ObsDict:
        n_actions, memory = self.config.n_actions, self.config.action_memory
        actions = np.zeros((memory, n_actions), dtype=np.float32)
        for i, a in enumerate(self._memory):
            actions[i, a] = 1.0
        return {"frames": np.stack(self._frames), "actions": actions.reshape(-1)}

    def _where(self) -> dict[str, Any]:
        state, g = self._state, self._subject.geometry
        return {
            "subject": self._subject.subject_id,
            "pose_mm": (state.x_mm, state.y_mm),
            "patient_mm": state.patient_xy,
            "bin": g.bin_of(state.x_mm, state.y_mm),
            "f_sacrum": self._subject.f_sacrum(state),
        }

    def _placement(self, options: Mapping[str, Any]) -> tuple[int | None, tuple[float, float] | None]:
        problems = []
        if unknown := sorted(set(options) - set(_OPTIONS)):
            problems.append(f"unknown options {unknown} (known: {list(_OPTIONS)})")
        subject = subject_option(options.get("subject"), [s.subject_id for s in self.subjects], problems)
        start = options.get("start")
        if start is not None:
            g = self.subjects[subject or 0].geometry
            start = (float(start[0]), float(start[1]))
            if not g.inside(*start):
                problems.append(
                    f"start {start} is outside the scanned area (u in [-0.5, {g.rows - 0.5}], "
                    f"v in [-0.5, {g.cols - 0.5}])"
                )
        if problems:
            raise TrainConfigError("Cannot place the episode: " + "; ".join(problems) + ".")
        return subject, start
