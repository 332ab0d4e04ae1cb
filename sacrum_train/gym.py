"""A Gymnasium environment over one navigation episode of the batched grid environment.

For tools that speak Gymnasium (env checkers, Stable-Baselines3, vector wrappers); our own trainer steps
`GridEnv` directly. The rules are `GridEnv`'s: this class only converts tensors to numpy and back.

    env = SacrumNavEnv(data, EnvConfig(frame_history=3, action_memory=5))
    obs, info = env.reset(seed=0, options={"subject": "S07", "start_bin": (5, 0)})
    obs, reward, terminated, truncated, info = env.step(Action.RIGHT)

or `gymnasium.make("SacrumNav-v0", data=data, config=...)` once this module is imported.
`SacrumProbe-v0` (`probe_env.SacrumProbeEnv`: the same actions on a simulated probe off the grid) is
registered here too.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, SupportsInt

import gymnasium
import numpy as np
import numpy.typing as npt
import torch
from gymnasium import spaces

from sacrum_train.data import GridData
from sacrum_train.env import EnvConfig, Event, GridEnv
from sacrum_train.errors import TrainConfigError

ENV_ID = "SacrumNav-v0"
PROBE_ENV_ID = "SacrumProbe-v0"
"""The off-grid environment of `probe_env` (the simulated probe over synthetic subjects)."""

_OPTIONS = ("subject", "start_bin")

ObsDict = dict[str, Any]  # str -> numpy array; Any because that is what spaces.Dict samples


class SacrumNavEnv(gymnasium.Env[ObsDict, np.int64]):
    """One navigation episode at a time, with Gymnasium's API.

    Observations are dicts: `frames` uint8 [frame_history, H, W] (the current bin's frame first) and
    `actions` float32 [action_memory * n_actions] (one-hot previous actions, the latest first; shape (0,)
    without action memory). Actions are `Action` values below `n_actions`.

    `reset(seed=s)` makes the episode and every frame drawn in it a function of `s`: the wrapped
    environment's torch generator is reseeded from `self.np_random` at every reset. Reaching a goal or a
    stop is `terminated`; the step limit (`config.max_steps`) is `truncated`, unless
    `config.time_limit_terminal`.

    Info, after every step: `event` (the `Event` name, lower case), `bin` (row, col) after the step,
    `subject` (its id), `is_success` (a correct stop, or with 4 actions a step that ends in a goal bin).
    After a reset: `bin` and `subject`.
    """

    # gymnasium.Env declares metadata as a plain attribute, so ClassVar would not type-check.
    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 4}  # noqa: RUF012
    observation_space: spaces.Dict
    action_space: spaces.Discrete

    def __init__(
        self,
        data: GridData,
        config: EnvConfig | None = None,
        split: str = "train",
        render_mode: str | None = None,
    ) -> None:
        """Args:
        data: the tensors (on any device; observations come back as numpy arrays).
        config: episode rules; default `EnvConfig()`.
        split: the subjects a reset without options draws from.
        render_mode: None or "rgb_array" (the current frame, gray as RGB).

        Raises:
            TrainDataError: the split has no subjects.
            TrainConfigError: an unknown render mode.
        """
        if render_mode not in (None, *self.metadata["render_modes"]):
            modes = self.metadata["render_modes"]
            raise TrainConfigError(
                f"Render mode {render_mode!r} is not supported; use None or one of {modes}."
            )
        self.data = data
        self.config = config if config is not None else EnvConfig()
        self.split = split
        self.render_mode = render_mode
        self._generator = torch.Generator(device=data.device)
        self._env = GridEnv(data, self.config, 1, data.subjects_in(split), self._generator)
        self._ended = False
        height, width = data.image_size
        n_actions = self.config.n_actions
        self.action_space = spaces.Discrete(n_actions)
        self.observation_space = spaces.Dict(
            {
                "frames": spaces.Box(0, 255, (self.config.frame_history, height, width), np.uint8),
                "actions": spaces.Box(0.0, 1.0, (self.config.action_memory * n_actions,), np.float32),
            }
        )

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[ObsDict, dict[str, Any]]:
        """Start an episode.

        Args:
            seed: seeds `self.np_random`, from which the episode's draws follow.
            options: `subject` (an id or an index into `data.subject_ids`, any split) and `start_bin`
                (a bin id or (row, col)); what is not given is drawn (subject from the split).

        Raises:
            TrainConfigError: unknown options or values out of range (all of them named).
        """
        subject, start_bin = self._placement(options or {})
        super().reset(seed=seed)
        self._generator.manual_seed(int(self.np_random.integers(2**63 - 1)))
        self._env.reset()
        if subject is not None or start_bin is not None:
            device = self.data.device
            self._env.place(
                torch.tensor([subject if subject is not None else int(self._env.subject[0])], device=device),
                torch.tensor([start_bin if start_bin is not None else int(self._env.bin[0])], device=device),
            )
        self._ended = False
        return self._observation(), self._where()

    def step(self, action: SupportsInt) -> tuple[ObsDict, float, bool, bool, dict[str, Any]]:
        """Apply one action.

        Raises:
            TrainConfigError: the action is not in the action space, or the episode has ended.
        """
        index = step_index(action, self.config.n_actions, self._ended)
        result = self._env.step(torch.tensor([index], device=self.data.device))
        event = Event(int(result.event[0]))
        terminated, truncated = bool(result.terminated[0]), bool(result.truncated[0])
        self._ended = terminated or truncated
        info = {"event": event.name.lower(), **self._where(), "is_success": bool(result.success[0])}
        return self._observation(), float(result.reward[0]), terminated, truncated, info

    def render(self) -> npt.NDArray[np.uint8] | None:
        """uint8 [H, W, 3]: the current frame (render mode "rgb_array"); None without a render mode."""
        if self.render_mode is None:
            return None
        frame = self._observation()["frames"][0]
        return np.repeat(frame[:, :, None], 3, axis=2)

    def _observation(self) -> ObsDict:
        # observe() gathers into new tensors, so the arrays are the caller's (check_env verifies it).
        obs = self._env.observe()
        return {"frames": obs.frames[0].cpu().numpy(), "actions": obs.actions[0].cpu().numpy()}

    def _where(self) -> dict[str, Any]:
        bin_id, cols = int(self._env.bin[0]), self.data.cols
        return {
            "bin": (bin_id // cols, bin_id % cols),
            "subject": self.data.subject_ids[int(self._env.subject[0])],
        }

    def _placement(self, options: Mapping[str, Any]) -> tuple[int | None, int | None]:
        data, problems = self.data, []
        unknown = sorted(set(options) - set(_OPTIONS))
        if unknown:
            problems.append(f"unknown options {unknown} (known: {list(_OPTIONS)})")
        subject = subject_option(options.get("subject"), list(data.subject_ids), problems)
        start = options.get("start_bin")
        if start is not None:
            row, col = (
                divmod(int(start), data.cols) if np.ndim(start) == 0 else (int(start[0]), int(start[1]))
            )
            in_grid = 0 <= row < data.rows and 0 <= col < data.cols
            if not in_grid:
                problems.append(
                    f"start_bin {start!r} is outside the {data.rows}x{data.cols} grid "
                    f"(a bin id 0..{data.n_bins - 1} or (row, col))"
                )
            start = row * data.cols + col if in_grid else None
        if problems:
            raise TrainConfigError("Cannot place the episode: " + "; ".join(problems) + ".")
        return subject, start


def step_index(action: SupportsInt, n_actions: int, ended: bool) -> int:
    """The action of a `step` as an index, once the episode may take one (both environments here).

    Raises:
        TrainConfigError: the action is not in Discrete(n_actions), or the episode has ended.
    """
    if ended:
        raise TrainConfigError("The episode has ended; call reset() before step().")
    index = int(action)
    if not 0 <= index < n_actions:
        raise TrainConfigError(f"Action {index} is not in Discrete({n_actions}).")
    return index


def subject_option(subject: Any, ids: list[str], problems: list[str]) -> int | None:
    """A `reset` option `subject` (an id or an index into `ids`) as an index; None when not given or bad
    (then `problems` says why)."""
    if subject is None:
        return None
    if isinstance(subject, str) and subject in ids:
        return ids.index(subject)
    if isinstance(subject, str) or not 0 <= int(subject) < len(ids):
        problems.append(f"subject {subject!r} is neither an id nor an index of {ids}")
        return None
    return int(subject)


def register() -> None:
    """Register `SacrumNav-v0` and `SacrumProbe-v0` with Gymnasium (again after a re-import: a no-op)."""
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(ENV_ID, entry_point=f"{__name__}:SacrumNavEnv")
    if PROBE_ENV_ID not in gymnasium.registry:
        gymnasium.register(PROBE_ENV_ID, entry_point="sacrum_train.probe_env:SacrumProbeEnv")


register()
