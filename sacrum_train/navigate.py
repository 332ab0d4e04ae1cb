"""Closed-loop navigation off the grid: a policy drives simulated probes over synthetic subjects, and each
run is recorded as the grid protocol records it, so `metrics.metrics_from_records` gives the paper's figures.

A *run* starts at a pose drawn uniformly inside one bin of the subject's grid (`starts_per_bin` per bin,
so every subject has rows x cols x starts_per_bin runs, the grid protocol's one run per start bin when
it is 1), with the start pose's frames over the whole frame history (each another of its frames, as on
the grid) and no previous actions. It asks the policy for at most `max_actions` actions and ends at its
first STOP. A move goes from the current continuous pose (`probe.move_probe`), the next frame is rendered
where the probe then is.

Decisions (docs/navigation.md):
    * Success: the run stopped with the probe over the sacrum (`ProbeSubject.over_sacrum`, the truth's
      rule of a sacrum bin) at the pose where it stopped.
    * A move is correct when it brings the probe closer to the sacrum: the fewest moves from the reached
      pose to a pose over the sacrum (`ProbeSubject.moves_to_sacrum`) is strictly smaller than from the
      pose before. A bump (a move refused at the border) is not correct; a STOP is correct over the sacrum.
      Eq. 1's n_t and n_c count as on the grid (`metrics`).
    * Every random draw of a run comes from its own generator, seeded by (seed, subject index, run); the
      noise is drawn as standard normals scaled by the noise level, so runs at different noise levels
      start from the same poses and differ only by the noise's size.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
import numpy.typing as npt
import pandas as pd
import torch

from sacrum_train.agents import Policy
from sacrum_train.env import Action, Observation
from sacrum_train.errors import TrainConfigError
from sacrum_train.evaluate import ObservationSpec
from sacrum_train.metrics import RECORD_COLUMNS
from sacrum_train.probe import ProbeConfig, ProbeState, ProbeSubject, move_probe, oracle_action

EXTRA_COLUMNS = (
    "noise_mm",
    "noise_deg",
    "drift_mm",
    "start_x_mm",
    "start_y_mm",
    "end_x_mm",
    "end_y_mm",
    "end_f_sacrum",
    "path_patient_mm",
)
"""Columns of the off-grid records beside `metrics.RECORD_COLUMNS`: the noise, the start and end pose (scan
frame), the sacrum fraction at the end and the path over the anatomy ("x,y x,y ...", patient frame)."""


@dataclass(frozen=True)
class NavigateSettings:
    """How many runs start where and how long they may go."""

    max_actions: int = 20
    """Actions per run at most (the paper's protocol: 20)."""
    starts_per_bin: int = 1
    """Start poses drawn inside each bin of the subject's grid."""
    seed: int = 0
    """Seed of every draw (start poses, drift directions, noise, frame slots)."""

    def __post_init__(self) -> None:
        if self.max_actions < 1 or self.starts_per_bin < 1:
            raise TrainConfigError(
                f"max_actions and starts_per_bin must be at least 1; got {self.max_actions}, "
                f"{self.starts_per_bin}."
            )


ProbeAct = Callable[[Observation | None, ProbeSubject, Sequence[ProbeState]], npt.NDArray[np.int64]]
"""(observations or None, the subject, where each probe is) -> one `Action` per run."""


class ProbePolicy(NamedTuple):
    """A policy for the simulated probe: an agent (frames in) or the oracle (the truth in)."""

    act: ProbeAct
    needs_frames: bool
    """False: no frame is rendered (the oracle knows where the probe is)."""
    spec: ObservationSpec = ObservationSpec()
    """What the observations hold (the agent's)."""


def agent_policy(policy: Policy, spec: ObservationSpec, device: str | torch.device = "cpu") -> ProbePolicy:
    """A trained agent's policy (`workflow.Agent.policy`) on rendered frames."""

    def act(
        obs: Observation | None, subject: ProbeSubject, states: Sequence[ProbeState]
    ) -> npt.NDArray[np.int64]:
        assert obs is not None
        with torch.no_grad():
            chosen = policy(Observation(obs.frames.to(device), obs.actions.to(device)))
        return np.asarray(chosen.cpu().numpy(), dtype=np.int64)

    return ProbePolicy(act, True, spec)


def oracle_policy() -> ProbePolicy:
    """The truth's policy (`probe.oracle_action`): towards the nearest sacrum pose, STOP over it."""

    def act(
        obs: Observation | None, subject: ProbeSubject, states: Sequence[ProbeState]
    ) -> npt.NDArray[np.int64]:
        return np.array([oracle_action(subject, s) for s in states], dtype=np.int64)

    return ProbePolicy(act, False)


@dataclass
class _Run:
    """One run under way."""

    state: ProbeState
    rng: np.random.Generator
    start: tuple[float, float]
    frames: list[npt.NDArray[np.uint8]] = field(default_factory=list)
    memory: list[int] = field(default_factory=list)
    taken: list[int] = field(default_factory=list)
    visited: list[int] = field(default_factory=list)
    path: list[tuple[float, float]] = field(default_factory=list)
    n_moves: int = 0
    n_correct_moves: int = 0
    correct_stop: int = 0
    bumps: int = 0
    stopped: bool = False


def start_states(subject: ProbeSubject, settings: NavigateSettings) -> list[_Run]:
    """The runs of a subject: `starts_per_bin` poses uniform in each bin, bins in id order."""
    g = subject.geometry
    runs = []
    for number in range(g.rows * g.cols * settings.starts_per_bin):
        rng = np.random.default_rng(np.random.SeedSequence([settings.seed, subject.index, number]))
        row, col = divmod(number // settings.starts_per_bin, g.cols)
        x, y = g.to_mm(row + rng.uniform(-0.5, 0.5), col + rng.uniform(-0.5, 0.5))
        state = ProbeState(x, y, drift_angle_rad=float(rng.uniform(0.0, 2.0 * math.pi)))
        runs.append(_Run(state, rng, (x, y)))
    return runs


def _show(run: _Run, subject: ProbeSubject, config: ProbeConfig, policy: ProbePolicy, first: bool) -> None:
    """Record where the run is now and render its next frame (the start: a frame per history slot)."""
    state = run.state
    g = subject.geometry
    row, col = g.bin_of(state.x_mm, state.y_mm)
    run.visited.append(row * g.cols + col)
    px, py = state.patient_xy
    run.path.append((px, py))
    if not policy.needs_frames:
        return
    for _ in range(policy.spec.frame_history if first else 1):
        slot, key = int(run.rng.integers(config.frames_per_pose)), int(run.rng.integers(2**31))
        run.frames.insert(0, subject.render(state, slot, key, config))
    del run.frames[policy.spec.frame_history :]


def _observation(runs: Sequence[_Run], spec: ObservationSpec) -> Observation:
    frames = torch.from_numpy(np.stack([np.stack(r.frames) for r in runs]))
    memory = torch.tensor(
        [r.memory + [-1] * (spec.action_memory - len(r.memory)) for r in runs], dtype=torch.int64
    )
    memory = memory.reshape(len(runs), spec.action_memory)
    one_hot = torch.nn.functional.one_hot(memory.clamp(min=0), spec.n_actions) * (memory >= 0)[..., None]
    return Observation(frames, one_hot.reshape(len(runs), -1).to(torch.float32))


def _checked(actions: npt.NDArray[np.int64], count: int) -> npt.NDArray[np.int64]:
    if actions.shape != (count,) or (count and (actions.min() < 0 or actions.max() > Action.STOP)):
        raise TrainConfigError(
            f"A policy must return {count} actions in 0..{int(Action.STOP)}; got {actions.tolist()}."
        )
    return actions


def _act(run: _Run, action: int, subject: ProbeSubject, config: ProbeConfig, policy: ProbePolicy) -> None:
    """Apply one action to a run: move (or stop), score it, show the frame where it ends."""
    run.taken.append(action)
    run.memory = [action, *run.memory][: policy.spec.action_memory]
    noise = run.rng.standard_normal(3)
    if action == Action.STOP:
        run.stopped = True
        run.correct_stop = int(subject.over_sacrum(run.state))
        return
    before = subject.moves_to_sacrum(run.state)
    bumped = move_probe(subject, run.state, action, config, noise)
    run.n_moves += 1
    run.bumps += bumped
    run.n_correct_moves += int(not bumped and subject.moves_to_sacrum(run.state) < before)
    _show(run, subject, config, policy, first=False)


def navigate_subject(
    policy: ProbePolicy, subject: ProbeSubject, config: ProbeConfig, settings: NavigateSettings
) -> pd.DataFrame:
    """Every run of one subject at one noise setting, stepped together (one policy call per step).

    Returns:
        One row per run: `metrics.RECORD_COLUMNS` (bins are those the poses lie in) and `EXTRA_COLUMNS`.

    Raises:
        TrainConfigError: the policy returned malformed actions.
    """
    runs = start_states(subject, settings)
    for run in runs:
        run.state.yaw_rad = math.radians(config.noise_deg) * float(run.rng.standard_normal())
        _show(run, subject, config, policy, first=True)
    for _ in range(settings.max_actions):
        active = [r for r in runs if not r.stopped]
        if not active:
            break
        obs = _observation(active, policy.spec) if policy.needs_frames else None
        actions = _checked(np.asarray(policy.act(obs, subject, [r.state for r in active])), len(active))
        for run, action in zip(active, actions.tolist(), strict=True):
            _act(run, int(action), subject, config, policy)
    return _records(runs, subject, config)


def _records(runs: Sequence[_Run], subject: ProbeSubject, config: ProbeConfig) -> pd.DataFrame:
    g = subject.geometry
    rows = []
    for run in runs:
        start_row, start_col = g.bin_of(*run.start)
        end = run.visited[-1]
        n_taken = len(run.taken)
        n_correct = run.n_correct_moves + run.correct_stop
        f_end = subject.f_sacrum(run.state)
        rows.append(
            {
                "split": "synth",
                "subject": subject.subject_id,
                "subject_index": subject.index,
                "start_row": start_row,
                "start_col": start_col,
                "actions": " ".join(map(str, run.taken)),
                "visited": " ".join(map(str, run.visited)),
                "n_actions_taken": n_taken,
                "stopped": run.stopped,
                "stop_row": end // g.cols if run.stopped else pd.NA,
                "stop_col": end % g.cols if run.stopped else pd.NA,
                "end": "stop" if run.stopped else "limit",
                "end_row": end // g.cols,
                "end_col": end % g.cols,
                "success": bool(run.correct_stop),
                "n_correct_actions": n_correct,
                "correctness": n_correct / n_taken if n_taken else math.nan,
                "n_moves": run.n_moves,
                "n_correct_moves": run.n_correct_moves,
                "move_correctness": run.n_correct_moves / run.n_moves if run.n_moves else math.nan,
                "border_bumps": run.bumps,
                "noise_mm": config.noise_mm,
                "noise_deg": config.noise_deg,
                "drift_mm": config.drift_mm,
                "start_x_mm": run.start[0],
                "start_y_mm": run.start[1],
                "end_x_mm": run.state.x_mm,
                "end_y_mm": run.state.y_mm,
                "end_f_sacrum": f_end,
                "path_patient_mm": " ".join(f"{x:.1f},{y:.1f}" for x, y in run.path),
            }
        )
    table = pd.DataFrame(rows, columns=[*RECORD_COLUMNS, *EXTRA_COLUMNS])
    for name in ("stop_row", "stop_col"):
        table[name] = table[name].astype("Int64")
    return table


def parse_path(text: str) -> npt.NDArray[np.float64]:
    """A run's `path_patient_mm` as float64 [points, 2] (X, Y)."""
    points = [tuple(map(float, p.split(","))) for p in str(text).split()]
    return np.asarray(points, dtype=np.float64).reshape(-1, 2)
