"""Benchmark: steps/s of the batched GridEnv against the authors' environment, side by side in one run.

    .venv/bin/python bench/env_speed.py [--rounds 3] [--min-time 1.0] [--threads 1] [--json OUT.json]

The authors' environment (hhase/gym_sacrum_env, TF1 / gym 0.14) cannot be installed here and its source
is not on this machine, so `AuthorsStyleEnv` is the *authors-style observation path (re-created from the
description, not their code)*: the per-step work that research note rl-anchors.md section 1.4 describes
and section 1.6 measured at about 4,700 steps/s (V-DQN: 1 frame) and 1,000 steps/s (M-DQN: 4 frames,
5 actions remembered) on this machine. Its own figure is printed next to those first.

Every case steps random actions, resets ended episodes and builds the observation of every environment at
every step. GridEnv runs at 272x258 (the authors' size) and 64x64 (the default training size), with the
V-DQN observation (1 frame) and the M-DQN one (4 frames, 5 actions), for several n_envs; each is compared
with the authors-style path of the same observation.
Cases are interleaved over `--rounds` rounds and the best round of each is kept (the machine is shared).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass

import numpy as np
import numpy.typing as npt
import torch

from sacrum_train.data import GridData, make_grid_data
from sacrum_train.env import EnvConfig, GridEnv, RewardConfig

AUTHORS_SIZE = (272, 258)
TRAIN_SIZE = (64, 64)
ROWS, COLS, FRAMES_PER_BIN = 11, 15, 5
FLAVOURS = {"V-DQN": (1, 0), "M-DQN": (4, 5)}  # (frame_history = prev_frames, action_memory = prev_actions)
MEASURED_AUTHORS = {"V-DQN": 4681, "M-DQN": 1000}  # steps/s of the real env, rl-anchors.md section 1.6
TARGETS = {(AUTHORS_SIZE, "M-DQN"): 20.0, (TRAIN_SIZE, "V-DQN"): 100.0, (TRAIN_SIZE, "M-DQN"): 100.0}
AUTHORS_LABEL = "authors-style observation path (re-created from the description, not their code)"

Transitions = list[list[list[list[tuple[float, int, float, bool]]]]]


def draw_goals(n_subjects: int, rng: np.random.Generator) -> npt.NDArray[np.bool_]:
    """bool [subjects, rows, cols]: 2 or 3 adjacent goal bins on rows 4-5 (where the sacrum lies)."""
    goals = np.zeros((n_subjects, ROWS, COLS), dtype=bool)
    for s in range(n_subjects):
        row, col, length = int(rng.integers(4, 6)), int(rng.integers(1, 5)), int(rng.integers(2, 4))
        goals[s, row, col : col + length] = True
    return goals


def build_transitions(goals: npt.NDArray[np.bool_], rewards: RewardConfig) -> Transitions:
    """`t[subject][state][action] = [(1.0, next_state, reward, done)]` for 5 actions, precomputed."""
    r, c = np.meshgrid(np.arange(ROWS), np.arange(COLS), indexing="ij")
    table: Transitions = []
    for subject_goals in goals:
        gr, gc = np.nonzero(subject_goals)
        distance = (np.abs(r[..., None] - gr) + np.abs(c[..., None] - gc)).min(axis=-1).reshape(-1)
        states = []
        for state in range(ROWS * COLS):
            row, col = divmod(state, COLS)
            nexts = [max(row - 1, 0) * COLS + col, min(row + 1, ROWS - 1) * COLS + col]
            nexts += [row * COLS + max(col - 1, 0), row * COLS + min(col + 1, COLS - 1), state]
            actions = []
            for action, nxt in enumerate(nexts):
                if action == 4:
                    hit = bool(subject_goals.reshape(-1)[state])
                    actions.append([(1.0, nxt, rewards.stop_correct if hit else rewards.stop_incorrect, hit)])
                elif nxt == state:
                    actions.append([(1.0, nxt, rewards.border, False)])
                else:
                    closer = distance[nxt] < distance[state]
                    actions.append([(1.0, nxt, rewards.closer if closer else rewards.further, False)])
            states.append(actions)
        table.append(states)
    return table


class AuthorsStyleEnv:
    """Authors-style observation path (re-created from the description, not their code).

    As rl-anchors.md section 1.4 describes the released env: every subject's frames as float64
    [165, 5, 272, 258]; a step looks its transition up in a precomputed table, rolls the ring of visited
    states (`np.roll`) and the one-hot action memory, then builds a float64 HWC observation
    [H, W, prev_frames + 1] channel by channel, drawing each history channel's frame index anew from a
    legacy Mersenne-Twister `RandomState` (what the global `np.random` is), and `np.dstack`s the action
    channel (row 0 holds the action memory) onto it. Unlike the released code, the action memory is
    filled (its guard kept it at zero); that costs the same.
    """

    def __init__(
        self,
        frames: list[npt.NDArray[np.float64]],
        transitions: Transitions,
        prev_frames: int,
        prev_actions: int,
        seed: int = 0,
        n_actions: int = 5,
        max_steps: int = 50,
    ) -> None:
        self.frames, self.transitions = frames, transitions
        self.prev_frames, self.prev_actions, self.n_actions, self.max_steps = (
            prev_frames,
            prev_actions,
            n_actions,
            max_steps,
        )
        self.random = np.random.RandomState(seed)
        self.height, self.width = frames[0].shape[2:]
        self.reset()

    def reset(self) -> npt.NDArray[np.float64]:
        self.patient = int(self.random.choice(len(self.frames)))
        self.state = int(self.random.randint(ROWS * COLS))
        self.states = np.full(self.prev_frames, self.state)
        self.actions = np.zeros(self.n_actions * self.prev_actions)
        self.counter = 0
        return self.generate_observation()

    def generate_observation(self) -> npt.NDArray[np.float64]:
        obs = np.zeros((self.height, self.width, self.prev_frames))
        for i in range(self.prev_frames):
            obs[:, :, i] = self.frames[self.patient][self.states[i], self.random.randint(FRAMES_PER_BIN)]
        memory = np.zeros((self.height, self.width, 1))
        memory[0, : len(self.actions), 0] = self.actions
        return np.dstack((obs, memory))

    def step(self, action: int) -> tuple[npt.NDArray[np.float64], float, bool, dict[str, object]]:
        _, self.state, reward, done = self.transitions[self.patient][self.state][action][0]
        self.counter += 1
        done = done or self.counter == self.max_steps
        self.states = np.roll(self.states, 1)
        self.states[0] = self.state
        if self.prev_actions:
            self.actions = np.roll(self.actions, self.n_actions)
            self.actions[: self.n_actions] = np.eye(self.n_actions)[action]
        return self.generate_observation(), reward, done, {}


def authors_stepper(env: AuthorsStyleEnv) -> Callable[[], int]:
    """One random step of the authors-style path (reset on done), as their benchmark stepped it."""

    def step() -> int:
        _, _, done, _ = env.step(int(env.random.randint(env.n_actions)))
        if done:
            env.reset()
        return 1

    return step


def grid_stepper(data: GridData, config: EnvConfig, n_envs: int) -> Callable[[], int]:
    """One random step of every environment, ended episodes reset, every observation built."""
    generator = torch.Generator().manual_seed(0)
    env = GridEnv(data, config, n_envs, tuple(range(len(data.subject_ids))), generator)

    def step() -> int:
        action = torch.randint(config.n_actions, (n_envs,), generator=generator)
        result = env.step(action)
        env.reset(result.terminated | result.truncated)
        obs = env.observe()
        assert obs.frames.shape == (n_envs, config.frame_history, *data.image_size)
        return n_envs

    return step


def steps_per_s(step: Callable[[], int], min_time_s: float) -> float:
    """Steps per second of `step` (which returns the steps it made), timed for at least `min_time_s`."""
    step()
    done, started = 0, time.perf_counter()
    while (elapsed := time.perf_counter() - started) < min_time_s:
        done += step()
    return done / elapsed


@dataclass
class Case:
    """One row of the table."""

    label: str
    flavour: str
    image_size: tuple[int, int]
    n_envs: int
    observe: str  # "authors-style" or "GridEnv.observe"
    steps_per_s: float = 0.0
    ratio: float | None = None
    target: float | None = None


def build_cases(
    n_subjects: int, n_envs: list[int], seed: int
) -> tuple[list[Case], dict[str, Callable[[], int]]]:
    """Every case and its stepper: 2 authors-style, then GridEnv per size, flavour, n_envs and observe."""
    rng = np.random.default_rng(seed)
    goals = draw_goals(n_subjects, rng)
    cases: list[Case] = []
    steppers: dict[str, Callable[[], int]] = {}
    height, width = AUTHORS_SIZE
    authors_frames = [rng.random((ROWS * COLS, FRAMES_PER_BIN, height, width)) for _ in range(n_subjects)]
    transitions = build_transitions(goals, RewardConfig())
    for flavour, (history, memory) in FLAVOURS.items():
        case = Case(f"{flavour} authors-style", flavour, AUTHORS_SIZE, 1, "authors-style")
        cases.append(case)
        steppers[case.label] = authors_stepper(
            AuthorsStyleEnv(authors_frames, transitions, history, memory, seed=seed)
        )
    for size in (AUTHORS_SIZE, TRAIN_SIZE):
        frames = rng.integers(0, 256, (n_subjects, ROWS, COLS, FRAMES_PER_BIN, *size), dtype=np.uint8)
        data = make_grid_data(frames, goals, [f"S{i:02d}" for i in range(n_subjects)], {"train": []})
        for flavour, (history, memory) in FLAVOURS.items():
            config = EnvConfig(frame_history=history, action_memory=memory)
            for n in n_envs:
                label = f"{flavour} GridEnv {size[0]}x{size[1]} n_envs={n}"
                cases.append(
                    Case(label, flavour, size, n, "GridEnv.observe", target=TARGETS.get((size, flavour)))
                )
                steppers[label] = grid_stepper(data, config, n)
    return cases, steppers


def measure(
    cases: list[Case], steppers: dict[str, Callable[[], int]], rounds: int, min_time_s: float
) -> None:
    """Fill in steps/s (best of the interleaved rounds) and the ratio to the same flavour's authors-style."""
    for _ in range(rounds):
        for case in cases:
            case.steps_per_s = max(case.steps_per_s, steps_per_s(steppers[case.label], min_time_s))
    authors = {c.flavour: c.steps_per_s for c in cases if c.observe == "authors-style"}
    for case in cases:
        case.ratio = case.steps_per_s / authors[case.flavour]


def render_table(cases: list[Case]) -> str:
    """Markdown table of the cases."""
    lines = [
        "| config | image | F, M | n_envs | observation | steps/s | × authors-style | target |",
        "|---|---|---|---:|---|---:|---:|---|",
    ]
    for c in cases:
        history, memory = FLAVOURS[c.flavour]
        target = "" if c.target is None else f"≥ {c.target:.0f}× {'✓' if (c.ratio or 0) >= c.target else '✗'}"
        lines.append(
            f"| {c.flavour} | {c.image_size[0]}x{c.image_size[1]} | {history}, {memory} | {c.n_envs} | "
            f"{c.observe} | {c.steps_per_s:,.0f} | {c.ratio:.1f} | {target} |"
        )
    return "\n".join(lines)


def main() -> None:
    """Run every case and print the table (and write JSON with --json)."""
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--subjects", type=int, default=3, help="subjects of random frames (authors-style: 463 MB each)"
    )
    parser.add_argument("--n-envs", type=int, nargs="+", default=[1, 64, 256, 1024])
    parser.add_argument(
        "--rounds", type=int, default=3, help="interleaved rounds; the best of each case is kept"
    )
    parser.add_argument("--min-time", type=float, default=1.0, help="seconds per case and round")
    parser.add_argument("--threads", type=int, default=1, help="torch threads")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", default=None, help="also write the results to this JSON file")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    load_before = os.getloadavg()
    cases, steppers = build_cases(args.subjects, args.n_envs, args.seed)
    measure(cases, steppers, args.rounds, args.min_time)
    print(f"{AUTHORS_LABEL}:")
    for c in cases[: len(FLAVOURS)]:
        real = MEASURED_AUTHORS[c.flavour]
        print(f"  {c.flavour}: {c.steps_per_s:,.0f} steps/s (the real env, rl-anchors 1.6: {real:,})")
    print()
    print(render_table(cases))
    machine = {
        "cpu_count": os.cpu_count(),
        "torch_threads": args.threads,
        "torch": torch.__version__,
        "numpy": np.__version__,
        "python": platform.python_version(),
        "load_average_before": load_before,
        "load_average_after": os.getloadavg(),
    }
    after = machine["load_average_after"]
    print(f"\nload average before {load_before}, after {after}; torch threads {args.threads}")
    if args.json:
        record = {"authors_style": AUTHORS_LABEL, "machine": machine, "cases": [asdict(c) for c in cases]}
        with open(args.json, "w") as f:
            json.dump(record, f, indent=2)


if __name__ == "__main__":
    main()
