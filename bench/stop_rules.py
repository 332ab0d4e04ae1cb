"""Benchmark: MS-DQN's stop decided over the frame history, against the paper's current-frame rule.

    .venv/bin/python bench/stop_rules.py RUN GRIDS [--out rules.csv] [--threads 1]

RUN is a trained MS-DQN run folder (its selected checkpoint and stop classifier), GRIDS the dataset it
trained on. The navigation policy stays the same; only the stop changes. A run stops when a statistic of
P(sacrum) over the observation's frames passes a threshold: the current frame alone (the paper's
Algorithm 1), or the mean / minimum over the current frame and the one or two before it (the frames of
the bins the agent just left). Every rule is scored at every threshold on val and test with the paper's
protocol; the threshold to read is the one with the best median val reachability (as
`tune_stop_threshold` chooses it).
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path

import pandas as pd
import torch

from sacrum_train.agents import Policy, greedy_policy, sacrum_probability
from sacrum_train.data import load_grid_data
from sacrum_train.env import Action, Observation
from sacrum_train.evaluate import evaluate_policy
from sacrum_train.models import FrameClassifier
from sacrum_train.runs import RunFolder
from sacrum_train.workflow import load_agent

THRESHOLDS = (0.5, 0.6, 0.7, 0.8, 0.9, 0.95)
RULES = (("mean", 1), ("mean", 2), ("min", 2), ("mean", 3), ("min", 3))


def frame_probabilities(classifier: FrameClassifier, frames: torch.Tensor) -> torch.Tensor:
    """P(sacrum) of every frame of every observation, [N, F] (frames uint8 [N, F, H, W])."""
    return torch.stack([sacrum_probability(classifier, frames[:, i:]) for i in range(frames.shape[1])], 1)


def stop_rule_policy(
    classifier: FrameClassifier, statistic: str, frames: int, threshold: float, move: Policy
) -> Policy:
    """Stop when the statistic of P(sacrum) over the first `frames` history frames passes `threshold`."""
    reduce: Callable[[torch.Tensor], torch.Tensor] = (
        (lambda p: p.mean(dim=1)) if statistic == "mean" else (lambda p: p.min(dim=1).values)
    )

    def act(obs: Observation) -> torch.Tensor:
        seen = reduce(frame_probabilities(classifier, obs.frames[:, :frames]))
        return torch.where(seen > threshold, Action.STOP, move(obs))

    return act


def main() -> None:
    """Score every rule at every threshold on val and test; print the val-chosen threshold per rule."""
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("run", type=Path, help="a trained MS-DQN run folder")
    parser.add_argument("grids", type=Path, help="the grid dataset it trained on")
    parser.add_argument("--out", type=Path, help="write every rule x threshold row to this CSV")
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    run = RunFolder.open(args.run)
    config = run.info["config"]
    if config.get("n_actions") != 4:
        parser.error(f"{args.run} is not an MS-DQN run (4 actions and a stop classifier)")
    data = load_grid_data(args.grids, tuple(config["image_size"]))
    frame_history = int(config["frame_history"])
    agent = load_agent(run, data)
    assert agent.q_net is not None
    assert agent.classifier is not None
    move = greedy_policy(agent.q_net)
    rows = []
    for statistic, frames in RULES:
        if frames > frame_history:
            continue
        for threshold in THRESHOLDS:
            row: dict[str, object] = {"rule": f"{statistic} of {frames}", "threshold": threshold}
            policy = stop_rule_policy(agent.classifier, statistic, frames, threshold, move)
            for split in ("val", "test"):
                summary = evaluate_policy(policy, data, split, spec=agent.spec, seed=config["seed"]).summary
                row.update({f"{split}/{key}": value for key, value in summary.items()})
            rows.append(row)
            print(
                f"{row['rule']:>10} > {threshold:.2f}: val median {row['val/reachability_median']:.3f}, "
                f"test {row['test/reachability_mean']:.3f} / {row['test/correctness_mean']:.3f}",
                flush=True,
            )
    table = pd.DataFrame(rows)
    if args.out is not None:
        table.to_csv(args.out, index=False)
    chosen = (
        table.sort_values(
            ["val/reachability_median", "val/reachability_mean", "threshold"], ascending=[False, False, True]
        )
        .groupby("rule", sort=False)
        .head(1)
    )
    print("\n| rule (threshold chosen on val) | test reachability | test correctness |\n|---|---|---|")
    for _, r in chosen.iterrows():
        print(
            f"| {r['rule']} ({r['threshold']:.2f}) | {100 * r['test/reachability_mean']:.1f} % "
            f"| {100 * r['test/correctness_mean']:.1f} % |"
        )


if __name__ == "__main__":
    main()
