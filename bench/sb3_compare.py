"""Benchmark: wall-clock time to a validation reachability level, our DQN trainer against SB3's DQN.

    .venv/bin/python bench/sb3_compare.py GRIDS --out DIR [--minutes 30] [--level 0.8] [--eval-every 5000]
        [--agent v-dqn|m-dqn|ms-dqn] [--stop-classifier RUN] [--set key=value ...] [--sb3-envs 1]
        [--sb3-extractor ours|nature] [--sb3-train-freq N] [--trainers ours,sb3] [--stop-at-level]
        [--threads 1]

Needs the `bench` extra (`pip install -e '.[bench]'`, i.e. stable-baselines3). Both trainers run one after
the other in this process on the same tensors (GRIDS loaded once at the config's image size):

* ours: `train_dqn` with the library defaults of the agent (`variant_defaults`), `eval_every` set to
  `--eval-every`; it evaluates on "val" itself (model selection) and we read the rows it logs.
* SB3: `stable_baselines3.DQN` on `SacrumNavEnv` (the same rules, via `env_config`), with our backbone as its
  features extractor and SB3's default Q head (MLP [64, 64], the shape of our value stream), and our
  hyperparameters where SB3 has them (lr, gamma, batch, buffer, train_freq, learning_starts, target update,
  epsilon schedule, grad clip, Huber loss). SB3's DQN has no double DQN, no dueling heads and no prioritized
  replay. `--sb3-extractor nature` gives SB3 its own default network instead (NatureCNN, as `CnnPolicy`
  and `MultiInputPolicy` come), `--sb3-train-freq` its own update ratio. V-DQN observations reach SB3 as
  a Box (the frames only); with action memory as a Dict, the one-hot actions concatenated to the features.
  A callback evaluates SB3's greedy `q_net` with the same `evaluate_policy` call (paper protocol, seed,
  max actions; MS-DQN: the stop classifier first).

Clocks: `train_s` excludes evaluation on both sides (and our trainer's checkpoint and metric writes after
each evaluation); `wall_s` includes every earlier evaluation. Both start before the trainer is built.
The `--minutes` cap (on `train_s`) and `--stop-at-level` are checked at evaluation points only, on both
sides. The level is met by the median validation reachability over subjects (our model-selection figure).

Writes DIR/curves.csv (one row per evaluation), DIR/curves.png, DIR/summary.json and DIR/ours/ (our run
folder), and prints a Markdown summary.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
import numpy.typing as npt
import torch
from gymnasium import spaces
from stable_baselines3 import DQN
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.common.vec_env import DummyVecEnv

from sacrum_train.agents import Policy, stop_first_policy
from sacrum_train.config import AgentKind, DQNConfig, build_config, variant_defaults
from sacrum_train.data import GridData, load_grid_data
from sacrum_train.dqn import env_config, observation_spec, train_dqn
from sacrum_train.env import Observation
from sacrum_train.evaluate import evaluate_policy
from sacrum_train.gym import ObsDict, SacrumNavEnv
from sacrum_train.models import FeatureExtractor, FrameClassifier, make_backbone
from sacrum_train.runs import RunFolder
from sacrum_train.workflow import load_stop_classifier

CURVE_COLUMNS = (
    "trainer",
    "step",
    "train_s",
    "wall_s",
    "eval_s",
    "reachability_median",
    "reachability_mean",
    "correctness_median",
)


# --- SB3 glue (also used by bench/train_speed.py) --------------------------------------------------------


class FramesOnly(gymnasium.ObservationWrapper[npt.NDArray[np.uint8], np.int64, ObsDict]):
    """SacrumNavEnv's `frames` as a Box observation (for observations without action memory)."""

    def __init__(self, env: gymnasium.Env[ObsDict, np.int64]) -> None:
        super().__init__(env)
        space = env.observation_space
        assert isinstance(space, spaces.Dict)
        self.observation_space = space["frames"]

    def observation(self, observation: ObsDict) -> npt.NDArray[np.uint8]:
        """The frames, uint8 [frame_history, H, W]."""
        frames: npt.NDArray[np.uint8] = observation["frames"]
        return frames


class BackboneExtractor(BaseFeaturesExtractor):
    """One of our backbones as SB3's features extractor; a Dict observation's `actions` are appended.

    SB3 hands it frames already divided by 255 (float), which our backbones take as scaled.
    """

    def __init__(
        self, observation_space: spaces.Space[Any], backbone: str, image_size: tuple[int, int]
    ) -> None:
        frames, extra = observation_space, 0
        if isinstance(observation_space, spaces.Dict):
            frames = observation_space["frames"]
            extra = int(np.prod(observation_space["actions"].shape or (0,)))
        assert frames.shape is not None
        cnn: FeatureExtractor = make_backbone(backbone, int(frames.shape[0]), image_size)
        super().__init__(observation_space, cnn.feature_dim + extra)
        self.cnn = cnn

    def forward(self, observations: torch.Tensor | dict[str, torch.Tensor]) -> torch.Tensor:
        """Features [N, D (+ actions)]."""
        if isinstance(observations, dict):
            return torch.cat([self.cnn(observations["frames"]), observations["actions"]], dim=1)
        features: torch.Tensor = self.cnn(observations)
        return features


def make_sb3_env(data: GridData, config: DQNConfig) -> gymnasium.Env[Any, np.int64]:
    """SacrumNavEnv with the config's rules, the frames alone when there is no action memory."""
    env = SacrumNavEnv(data, env_config(config))
    return FramesOnly(env) if config.action_memory == 0 else env


def make_sb3_dqn(data: GridData, config: DQNConfig, n_envs: int = 1, extractor: str = "ours") -> DQN:
    """SB3's DQN with our hyperparameters where SB3 has them, and our backbone (`extractor` "ours") or
    SB3's own default, NatureCNN (`extractor` "nature": `CnnPolicy` / `MultiInputPolicy` as they come).

    With n_envs > 1 (a multiple of train_freq), every vector step is followed by n_envs / train_freq
    updates, keeping one update per train_freq transitions.
    """
    if n_envs == 1:
        train_freq, gradient_steps = config.train_freq, 1
    elif n_envs % config.train_freq == 0:
        train_freq, gradient_steps = 1, n_envs // config.train_freq
    else:
        raise ValueError(
            f"--sb3-envs must be 1 or a multiple of train_freq {config.train_freq}; got {n_envs}"
        )
    vec = DummyVecEnv([lambda: make_sb3_env(data, config) for _ in range(n_envs)])
    return DQN(
        "MultiInputPolicy" if config.action_memory else "CnnPolicy",
        vec,
        learning_rate=config.lr,
        buffer_size=config.buffer_size,
        learning_starts=config.learning_starts,
        batch_size=config.batch_size,
        tau=1.0,
        gamma=config.gamma,
        train_freq=train_freq,
        gradient_steps=gradient_steps,
        target_update_interval=config.target_update,
        exploration_fraction=config.exploration_fraction,
        exploration_initial_eps=config.eps_start,
        exploration_final_eps=config.eps_final,
        max_grad_norm=config.max_grad_norm,
        policy_kwargs=_sb3_policy_kwargs(config, extractor),
        seed=config.seed,
        device=str(data.device),
    )


def _sb3_policy_kwargs(config: DQNConfig, extractor: str) -> dict[str, Any]:
    if extractor == "nature":
        return {"net_arch": [64, 64]}  # SB3's default extractor and Q head
    if extractor != "ours":
        raise ValueError(f"the SB3 extractor is 'ours' or 'nature', not {extractor!r}")
    return {
        "features_extractor_class": BackboneExtractor,
        "features_extractor_kwargs": {"backbone": config.backbone, "image_size": config.image_size},
        "net_arch": [64, 64],
    }


def sb3_greedy_policy(model: DQN) -> Policy:
    """SB3's greedy action of its online Q-network, as our Policy (Observation -> actions)."""
    q_net = model.q_net
    with_actions = isinstance(model.observation_space, spaces.Dict)

    @torch.no_grad()
    def act(obs: Observation) -> torch.Tensor:
        q_net.set_training_mode(False)
        x: torch.Tensor | dict[str, torch.Tensor] = (
            {"frames": obs.frames, "actions": obs.actions} if with_actions else obs.frames
        )
        actions: torch.Tensor = q_net(x).argmax(dim=1)
        return actions

    return act


# --- the comparison ---------------------------------------------------------------------------------------


class TimeUpError(Exception):
    """Raised from our trainer's progress callback to end it at the cap."""


@dataclass
class Curve:
    """One trainer's evaluations, and when to stop it."""

    trainer: str
    level: float
    cap_s: float
    stop_at_level: bool
    rows: list[dict[str, Any]] = field(default_factory=list)

    def record(
        self, step: int, train_s: float, wall_s: float, eval_s: float, summary: dict[str, float]
    ) -> bool:
        """Add one evaluation; False when the trainer should stop."""
        row: dict[str, Any] = {
            "trainer": self.trainer,
            "step": step,
            "train_s": round(train_s, 2),
            "wall_s": round(wall_s, 2),
            "eval_s": round(eval_s, 2),
            "reachability_median": float(summary["reachability_median"]),
            "reachability_mean": float(summary["reachability_mean"]),
            "correctness_median": float(summary["correctness_median"]),
        }
        self.rows.append(row)
        print(
            f"  [{self.trainer}] step {step:>7}  train {train_s / 60:6.2f} min  "
            f"val reachability median {row['reachability_median']:.3f}  (eval {eval_s:.1f} s)",
            flush=True,
        )
        reached = row["reachability_median"] >= self.level
        return train_s < self.cap_s and not (self.stop_at_level and reached)

    def reached(self) -> dict[str, Any] | None:
        """The first evaluation at or above the level."""
        return next((r for r in self.rows if r["reachability_median"] >= self.level), None)

    def summary(self) -> dict[str, Any]:
        """Time to the level, the best level and how far the trainer went."""
        first = self.reached()
        best = max(self.rows, key=lambda r: r["reachability_median"], default=None)
        last = self.rows[-1] if self.rows else {"step": 0, "train_s": 0.0}
        return {
            "trainer": self.trainer,
            "level": self.level,
            "reached_train_s": first["train_s"] if first else None,
            "reached_step": first["step"] if first else None,
            "best_reachability_median": best["reachability_median"] if best else float("nan"),
            "best_step": best["step"] if best else None,
            "best_train_s": best["train_s"] if best else None,
            "steps": last["step"],
            "train_s": last["train_s"],
            "steps_per_train_s": last["step"] / max(float(last["train_s"]), 1e-9),
        }


def run_ours(
    data: GridData,
    config: DQNConfig,
    kind: AgentKind,
    out: Path,
    classifier: FrameClassifier | None,
    curve: Curve,
) -> None:
    """train_dqn until its steps are done or the curve says stop; evaluation time is taken off its clock."""
    started = time.perf_counter()
    excluded = 0.0

    def progress(step: int, total: int, row: dict[str, float]) -> None:
        nonlocal excluded
        now = time.perf_counter()
        wall = float(row["wall_s"])  # measured just before this evaluation, earlier ones included
        # Our clock starts before train_dqn builds the trainer, its own just after: the few ms between
        # count as this first evaluation's.
        eval_s = now - (started + wall)
        train_s = wall - excluded
        excluded += eval_s
        summary = {k.removeprefix("val/"): v for k, v in row.items() if k.startswith("val/")}
        if not curve.record(step, train_s, wall, eval_s, summary):
            raise TimeUpError

    run = RunFolder.create(out, str(kind), config, data, "cpu", force=True)
    with contextlib.suppress(TimeUpError):
        train_dqn(data, config, run, classifier=classifier, progress=progress)


class _SB3Eval(BaseCallback):
    """Evaluates SB3's policy every `every` env steps (and at the end) with our evaluate_policy."""

    def __init__(
        self, evaluate: Callable[[], dict[str, float]], every: int, total: int, started: float, curve: Curve
    ):
        super().__init__()
        self.evaluate, self.every, self.total, self.started, self.curve = (
            evaluate,
            every,
            total,
            started,
            curve,
        )
        self.excluded = 0.0
        self.next_eval = every

    def _on_step(self) -> bool:
        step = int(self.num_timesteps)
        if step < self.next_eval and step < self.total:
            return True
        self.next_eval += self.every
        begin = time.perf_counter()
        summary = self.evaluate()
        eval_s = time.perf_counter() - begin
        wall = begin - self.started
        go_on = self.curve.record(step, wall - self.excluded, wall, eval_s, summary)
        self.excluded += eval_s
        return go_on and step < self.total


def run_sb3(
    data: GridData,
    config: DQNConfig,
    n_envs: int,
    every: int,
    classifier: FrameClassifier | None,
    curve: Curve,
    extractor: str = "ours",
) -> None:
    """SB3's DQN on the gym wrapper until the steps are done or the curve says stop."""
    started = time.perf_counter()
    model = make_sb3_dqn(data, config, n_envs, extractor)
    policy = sb3_greedy_policy(model)
    if classifier is not None:
        policy = stop_first_policy(classifier, config.stop_threshold, policy)
    spec = observation_spec(config)

    def evaluate() -> dict[str, float]:
        result = evaluate_policy(
            policy, data, "val", spec=spec, max_actions=config.eval_actions, seed=config.seed
        )
        return result.summary

    model.learn(config.steps, callback=_SB3Eval(evaluate, every, config.steps, started, curve))


def write_plot(path: Path, curves: list[Curve], level: float) -> None:
    """Val reachability against training time and against env steps, one line per trainer."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11.0, 4.0), dpi=110, layout="constrained")
    by_time, by_step = fig.subplots(1, 2, sharey=True)
    for curve in curves:
        minutes = [r["train_s"] / 60 for r in curve.rows]
        steps = [r["step"] / 1000 for r in curve.rows]
        values = [r["reachability_median"] for r in curve.rows]
        by_time.plot(minutes, values, marker="o", markersize=3, label=curve.trainer)
        by_step.plot(steps, values, marker="o", markersize=3, label=curve.trainer)
    for ax, label in (
        (by_time, "training time, min (evaluation excluded)"),
        (by_step, "env steps, thousands"),
    ):
        ax.axhline(level, color="0.5", linestyle="--", linewidth=1)
        ax.set_xlabel(label)
        ax.grid(True, color="0.9")
    by_time.set_ylabel("val reachability (median over subjects)")
    by_time.legend()
    fig.savefig(path, format="png")


def _overrides(pairs: list[str]) -> dict[str, Any]:
    import yaml

    values: dict[str, Any] = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep:
            raise SystemExit(f"--set takes key=value (e.g. n_envs=1); got {pair!r}")
        values[key] = yaml.safe_load(value)
    return values


def _time(seconds: float | None, cap_min: float) -> str:
    return f"{seconds / 60:.2f} min" if seconds is not None else f"not reached in {cap_min:g} min"


def print_summary(summaries: list[dict[str, Any]], cap_min: float) -> None:
    """A Markdown table of the outcome, and the speed-up to the level when both reached it."""
    level = summaries[0]["level"]
    print(
        f"\n| trainer | time to val reachability >= {level:g} | at step | best level (step, min) | steps | "
        "train min | steps/s |"
    )
    print("|---|---|---|---|---|---|---|")
    for s in summaries:
        best_min = s["best_train_s"] / 60 if s["best_train_s"] is not None else float("nan")
        print(
            f"| {s['trainer']} | {_time(s['reached_train_s'], cap_min)} | {s['reached_step'] or '-'} | "
            f"{s['best_reachability_median']:.3f} ({s['best_step']}, {best_min:.2f}) | {s['steps']} | "
            f"{s['train_s'] / 60:.2f} | {s['steps_per_train_s']:.1f} |"
        )
    times = {s["trainer"]: s["reached_train_s"] for s in summaries}
    if times.get("ours") and times.get("sb3"):
        print(
            f"\nours reached {level:g} {times['sb3'] / times['ours']:.1f}x sooner than SB3 (target: >= 5x)."
        )


def main() -> None:
    """Parse the command line, run the trainers and write the curves."""
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("grids", type=Path, help="a labelled, split grid dataset folder")
    parser.add_argument("--out", type=Path, required=True, help="folder for curves.csv, curves.png, ...")
    parser.add_argument("--agent", choices=["v-dqn", "m-dqn", "ms-dqn"], default="v-dqn")
    parser.add_argument("--stop-classifier", type=Path, help="MS-DQN: a classifier run folder")
    parser.add_argument("--minutes", type=float, default=30.0, help="training-time cap per trainer")
    parser.add_argument("--level", type=float, default=0.8, help="val reachability (median) to reach")
    parser.add_argument("--eval-every", type=int, default=5000, help="env steps between evaluations")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="config override")
    parser.add_argument("--sb3-envs", type=int, default=1, help="SB3's environments (1, or k * train_freq)")
    parser.add_argument(
        "--sb3-extractor",
        choices=["ours", "nature"],
        default="ours",
        help="SB3's features extractor: our backbone, or SB3's default NatureCNN",
    )
    parser.add_argument(
        "--sb3-train-freq", type=int, help="SB3's env steps per update (default: the config's train_freq)"
    )
    parser.add_argument("--trainers", default="ours,sb3", help="which to run, in order")
    parser.add_argument("--stop-at-level", action="store_true", help="stop a trainer once it reaches --level")
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    kind = AgentKind(args.agent)
    base = replace(variant_defaults(kind), eval_every=args.eval_every, device="cpu", threads=args.threads)
    config = build_config(DQNConfig, base, None, _overrides(args.set))
    if config.n_actions == 4 and args.stop_classifier is None:
        parser.error("--agent ms-dqn needs --stop-classifier RUN (a classifier run folder)")
    classifier = None
    if args.stop_classifier is not None:
        classifier = load_stop_classifier(args.stop_classifier / "checkpoints" / "best.pt", "cpu")
    loading = time.perf_counter()
    data = load_grid_data(args.grids, config.image_size)
    print(
        f"loaded {len(data.subject_ids)} subjects at {data.image_size} "
        f"in {time.perf_counter() - loading:.0f} s; splits { {k: len(v) for k, v in data.splits.items()} }; "
        f"load {os.getloadavg()[0]:.1f}",
        flush=True,
    )
    args.out.mkdir(parents=True, exist_ok=True)
    curves = []
    for trainer in args.trainers.split(","):
        curve = Curve(trainer, args.level, args.minutes * 60, args.stop_at_level)
        print(f"{trainer}: load {os.getloadavg()[0]:.1f}", flush=True)
        if trainer == "ours":
            run_ours(data, config, kind, args.out / "ours", classifier, curve)
        elif trainer == "sb3":
            sb3_config = config
            if args.sb3_train_freq is not None:
                sb3_config = replace(config, train_freq=args.sb3_train_freq)
            run_sb3(data, sb3_config, args.sb3_envs, args.eval_every, classifier, curve, args.sb3_extractor)
        else:
            parser.error(f"unknown trainer {trainer!r}: use ours and/or sb3")
        curves.append(curve)
    import pandas as pd

    pd.DataFrame([r for c in curves for r in c.rows], columns=list(CURVE_COLUMNS)).to_csv(
        args.out / "curves.csv", index=False
    )
    write_plot(args.out / "curves.png", curves, args.level)
    summaries = [c.summary() for c in curves]
    info = {
        "config": asdict(config),
        "sb3_envs": args.sb3_envs,
        "sb3_extractor": args.sb3_extractor,
        "sb3_train_freq": args.sb3_train_freq or config.train_freq,
        "minutes": args.minutes,
        "summaries": summaries,
    }
    (args.out / "summary.json").write_text(json.dumps(info, indent=2, default=str) + "\n", encoding="utf-8")
    print_summary(summaries, args.minutes)
    print(f"\nwrote {args.out / 'curves.csv'}, {args.out / 'curves.png'}, {args.out / 'summary.json'}")


if __name__ == "__main__":
    main()
