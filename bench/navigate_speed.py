"""Benchmark: steps/s of the off-grid probe (`SacrumProbe-v0`), what limits it, and the oracle's success.

    .venv/bin/python bench/navigate_speed.py [--preset tiny paper] [--steps 300] [--oracle-subjects 4]

Per preset, subject S01 of `sacrum-data synth --seed 0` is drawn once (its scene and sacrum map, timed),
then the environment steps random moves (a stop now and then, episodes reset when they end) with the
M-DQN observation (3 frames, 5 actions remembered) at 64 x 64 and at the renderer's own size (the
preset's `image_shape_px`, the size a synthetic recording is rendered at). A second pass under cProfile
says where the time goes: the renderer (`Renderer.render`), the resize to the agent's size, the truth
(`truth_at`, the lattice distance to the sacrum) and the rest. Then the oracle (`navigate.oracle_policy`)
drives every start of `--oracle-subjects` subjects at noise 0, 1, 2 and 5 mm (1 degree per mm): its
reachability is the ceiling an agent can reach off the grid (no frames are rendered for it).
"""

from __future__ import annotations

import argparse
import cProfile
import json
import os
import platform
import pstats
import time

import cv2
import numpy as np
import pandas as pd

from sacrum_train.env import EnvConfig
from sacrum_train.metrics import metrics_from_records
from sacrum_train.navigate import NavigateSettings, navigate_subject, oracle_policy
from sacrum_train.probe import ProbeConfig, ProbeSubject
from sacrum_train.probe_env import SacrumProbeEnv

M_DQN = EnvConfig(frame_history=3, action_memory=5)
NOISE_MM = (0.0, 1.0, 2.0, 5.0)


def step_rate(env: SacrumProbeEnv, steps: int, seed: int) -> float:
    """Steps per second over `steps` random actions (a reset counts as part of the work)."""
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    started = time.perf_counter()
    for _ in range(steps):
        action = int(rng.integers(4)) if rng.random() > 0.05 else 4
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - started)


def profile_shares(env: SacrumProbeEnv, steps: int, seed: int) -> dict[str, float]:
    """Shares of the stepping time: renderer, resize, truth and lattice distance, everything else."""
    profiler = cProfile.Profile()
    profiler.enable()
    step_rate(env, steps, seed)
    profiler.disable()
    stats = pstats.Stats(profiler).stats  # type: ignore[attr-defined]
    total = max(v[3] for k, v in stats.items() if k[2] == "step_rate")

    def cumulative(file_part: str, name: str) -> float:
        return sum(v[3] for k, v in stats.items() if file_part in k[0] and k[2] == name)

    shares = {
        "renderer": cumulative("synth/render.py", "render"),
        "resize": cumulative("sacrum_train/data.py", "resize_frames"),
        "truth_at": cumulative("synth/render.py", "truth_at"),
        "moves_to_sacrum": cumulative("sacrum_train/probe.py", "moves_to_sacrum"),
    }
    shares["other"] = total - sum(shares.values())
    return {k: round(v / total, 3) for k, v in shares.items()}


def oracle_success(preset: str, n_subjects: int, seed: int) -> list[dict[str, float]]:
    """The oracle's figures per noise level over every start (165 per subject)."""
    subjects = [ProbeSubject.draw(preset, seed, i) for i in range(n_subjects)]
    rows = []
    for level in NOISE_MM:
        config = ProbeConfig(noise_mm=level, noise_deg=level)
        started = time.perf_counter()
        records = pd.concat(
            [navigate_subject(oracle_policy(), s, config, NavigateSettings()) for s in subjects]
        )
        _, summary = metrics_from_records(records)
        rows.append(
            {
                "noise_mm": level,
                "reachability_mean": round(summary["reachability_mean"], 4),
                "correctness_mean": round(summary["correctness_mean"], 4),
                "runs": summary["runs"],
                "seconds": round(time.perf_counter() - started, 1),
            }
        )
    return rows


def main() -> None:
    """Measure each preset and print one JSON line per figure."""
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--preset", nargs="+", default=["tiny", "paper"])
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--oracle-subjects", type=int, default=4)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", help="also write every figure to this file")
    args = parser.parse_args()
    cv2.setNumThreads(1)
    results: list[dict[str, object]] = [
        {
            "machine": platform.processor() or platform.machine(),
            "cpus": os.cpu_count(),
            "load": os.getloadavg(),
        }
    ]
    print(json.dumps(results[0]), flush=True)
    for preset in args.preset:
        started = time.perf_counter()
        subject = ProbeSubject.draw(preset, args.seed, 0)
        setup_s = time.perf_counter() - started
        native = subject.scene.preset.image_shape_px
        for size in ((64, 64), None):
            probe = ProbeConfig(noise_mm=2.0, noise_deg=2.0, image_size=size)
            env = SacrumProbeEnv(subjects=[subject], probe=probe, config=M_DQN)
            row: dict[str, object] = {
                "preset": preset,
                "image": "x".join(map(str, size or native)),
                "renderer_image": "x".join(map(str, native)),
                "subject_setup_s": round(setup_s, 2),
                "steps_per_s": round(step_rate(env, args.steps, args.seed), 1),
                "profile_share": profile_shares(env, args.steps, args.seed + 1),
            }
            results.append(row)
            print(json.dumps(row), flush=True)
    for preset in args.preset:
        for figures in oracle_success(preset, args.oracle_subjects, args.seed):
            results.append({"preset": preset, "oracle": figures})
            print(json.dumps(results[-1]), flush=True)
    if args.json:
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump(results, f, indent=2)


if __name__ == "__main__":
    main()
