"""Benchmark: how well the stop classifier generalises to unseen subjects, per preset and variability.

    .venv/bin/python bench/stop_difficulty.py --preset paper --seed 0      # the default budget: 4,000 updates
    .venv/bin/python bench/stop_difficulty.py --preset hard --variability 1.0 0.6 --steps 2000
    .venv/bin/python bench/stop_difficulty.py --preset paper --anatomy-variability 0.15 0.05
    .venv/bin/python bench/stop_difficulty.py --preset hard --signatures '{"window_fraction": 0.3}'
    .venv/bin/python bench/stop_difficulty.py --preset paper --seed 0 --band-only   # no training

Subjects are drawn as `sacrum-data synth` draws them, but the grid is rendered directly (no recording,
no ingest): 5 frames per bin, 0.7 mm apart along the sweep around the bin centre, resized to the
training size; a bin is sacrum when the sacrum lies under at least 25 % of the aperture at its centre
(the rule of `label --from-truth`). The stop classifier of `sacrum-train classifier` is trained on the
first subjects (25 / 4 / 5 for 34) and scored on the test subjects' frames: the model the trainer
delivers (best.pt, chosen on the validation subjects; MS-DQN stops with it), and the final model as
`final_*` (what this bench reported until session 10). The paper reports > 99 %
accuracy for its stop classifier on real recordings: a preset meant to be as hard as the paper's data
should let the classifier come close to that (`paper` is calibrated on this bench, docs/benchmarks.md).
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import tempfile
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt
import torch

from sacrum_data.synth.presets import Preset, get_preset
from sacrum_data.synth.scene import subject_renderer
from sacrum_data.synth.subject_params import SignatureRanges
from sacrum_train.config import SupervisedConfig
from sacrum_train.data import make_grid_data
from sacrum_train.models import FrameClassifier
from sacrum_train.runs import RunFolder, load_checkpoint_file
from sacrum_train.supervised import score_classifier, train_frame_classifier
from sacrum_train.workflow import load_stop_classifier

COLS = 15
THRESHOLDS = (0.5, 0.6, 0.7, 0.8, 0.9, 0.95, 0.98)
FRAME_STEPS_MM = (-1.4, -0.7, 0.0, 0.7, 1.4)
BAND_MARGINS = (0.02, 0.05, 0.1)
"""Margins around the label's 25 % threshold, in fractions of the aperture over the sacrum."""


Grid = tuple[npt.NDArray[np.uint8], npt.NDArray[np.bool_], npt.NDArray[np.float64]]


def render_grid(preset: Preset, seed: int, index: int, size: int) -> Grid:
    """One subject's grid: frames uint8 [rows, cols, 5, size, size], its sacrum bins [rows, cols] and
    the fraction of the aperture over the sacrum at each bin centre [rows, cols]."""
    renderer, plan = subject_renderer(preset, seed, index)
    rows = plan.n_sweeps
    frames = np.empty((rows, COLS, len(FRAME_STEPS_MM), size, size), np.uint8)
    fraction = np.zeros((rows, COLS))
    for row in range(rows):
        x = float(plan.x_mm[row])
        low = min(plan.y_start_mm[row], plan.y_end_mm[row])
        length = abs(plan.y_end_mm[row] - plan.y_start_mm[row])
        for col in range(COLS):
            centre = low + (col + 0.5) * length / COLS
            fraction[row, col] = renderer.truth_at(x, centre, 0.0).f_sacrum
            for k, dy in enumerate(FRAME_STEPS_MM):
                image, _ = renderer.render(x, centre + dy, 0.0, frame_key=(row * COLS + col) * 8 + k)
                frames[row, col, k] = cv2.resize(image, (size, size), interpolation=cv2.INTER_AREA)
    return frames, fraction >= 0.25, fraction


def cohort_grids(preset: Preset, args: argparse.Namespace) -> list[Grid]:
    """Every subject's grid, rendered, or read from `--cache` where an earlier run rendered it."""
    if args.cache is None:
        return [render_grid(preset, args.seed, i, args.size) for i in range(args.subjects)]
    key = json.dumps([dataclasses.asdict(preset), args.seed, args.subjects, args.size], sort_keys=True)
    path = args.cache / f"grids-{hashlib.sha256(key.encode()).hexdigest()[:16]}.npz"
    if path.exists():
        with np.load(path) as stored:
            return [(stored[f"f{i}"], stored[f"g{i}"], stored[f"a{i}"]) for i in range(args.subjects)]
    grids = [render_grid(preset, args.seed, i, args.size) for i in range(args.subjects)]
    args.cache.mkdir(parents=True, exist_ok=True)
    arrays = {f"{name}{i}": g[j] for i, g in enumerate(grids) for j, name in enumerate("fga")}
    np.savez(path, **arrays)  # type: ignore[arg-type]
    return grids


def frame_probabilities(model: torch.nn.Module, data: Any, split: str) -> npt.NDArray[np.float64]:
    """P(sacrum) of every frame of a split's subjects, [subjects, bins, frames]."""
    subjects = data.subjects_in(split)
    with torch.no_grad():
        model.eval()
        out = [
            model(data.frames[s].reshape(-1, 1, *data.frames.shape[-2:])).softmax(dim=1)[:, 1]
            for s in subjects
        ]
    return torch.stack(out).reshape(len(subjects), data.n_bins, -1).numpy().astype(np.float64)


def error_breakdown(
    probability: npt.NDArray[np.float64], fraction: npt.NDArray[np.float64], threshold: float
) -> dict[str, Any]:
    """Frame errors by the aperture's sacrum fraction at the bin centre: where the classifier errs."""
    truth = fraction >= 0.25
    wrong = (probability > threshold) != truth[..., None]
    buckets = {"0": fraction == 0, "(0,0.15)": (fraction > 0) & (fraction < 0.15)}
    buckets |= {"[0.15,0.25)": (fraction >= 0.15) & (fraction < 0.25)}
    buckets |= {"[0.25,0.4)": (fraction >= 0.25) & (fraction < 0.4), ">=0.4": fraction >= 0.4}
    return {
        name: {"frames": int(mask.sum()) * wrong.shape[-1], "errors": int(wrong[mask].sum())}
        for name, mask in buckets.items()
    }


def threshold_band(fraction: npt.NDArray[np.float64]) -> dict[str, Any]:
    """How many test bins lie near the label's 25 % threshold, and the accuracy of a classifier that
    reads the fraction to within each margin and guesses inside it (right half the time): the ceiling
    the threshold itself sets, whatever the images show."""
    near = {str(m): int((np.abs(fraction - 0.25) < m).sum()) for m in BAND_MARGINS}
    ceiling = {m: round(1 - count / (2 * fraction.size), 4) for m, count in near.items()}
    return {"bins": int(fraction.size), "within": near, "accuracy_if_guessed_within": ceiling}


def score(preset: Preset, args: argparse.Namespace) -> dict[str, Any]:
    """Render a cohort, train the stop classifier on its train subjects, score it on the test subjects
    (`--band-only`: only how near the label's threshold the test bins lie)."""
    started = time.perf_counter()
    grids = cohort_grids(preset, args)
    render_s = time.perf_counter() - started
    # Subjects without a sacrum bin cannot be labelled (it happens only with extreme spreads).
    grids = [g for g in grids if g[1].any()]
    n = len(grids)
    test, val = args.test, args.val
    test_fraction = np.stack([g[2] for g in grids[n - test :]]).reshape(test, -1)
    band = {"threshold_band": threshold_band(test_fraction)}
    if args.band_only:
        return {"subjects": n} | band
    splits = {
        "train": range(n - val - test),
        "val": range(n - val - test, n - test),
        "test": range(n - test, n),
    }
    data = make_grid_data(
        np.stack([g[0] for g in grids]),
        np.stack([g[1] for g in grids]),
        [f"S{i:02d}" for i in range(n)],
        {k: list(v) for k, v in splits.items()},
    )
    config = SupervisedConfig(
        image_size=(args.size, args.size), steps=args.steps, seed=args.seed, **args.train
    )
    with tempfile.TemporaryDirectory() as tmp:
        run = RunFolder.create(Path(tmp) / "run", "classifier", config, data, "cpu")
        final = train_frame_classifier(data, config, run, stop=True)
        # What `sacrum-train classifier` delivers and MS-DQN stops with: best.pt, chosen on val.
        delivered = load_stop_classifier(run.checkpoint_path("best"), "cpu")
        best_step = int(load_checkpoint_file(run.checkpoint_path("best"))["step"])
    result: dict[str, Any] = {
        "subjects": n,
        "sacrum_fraction": round(float(data.goals.float().mean()), 3),
        "best_step": best_step,
    } | band
    result |= model_figures(delivered, data, test_fraction, "")
    result |= model_figures(final, data, test_fraction, "final_")
    return result | {
        "render_s": round(render_s, 1),
        "total_s": round(time.perf_counter() - started, 1),
    }


def model_figures(
    model: FrameClassifier, data: Any, test_fraction: npt.NDArray[np.float64], prefix: str
) -> dict[str, Any]:
    """A classifier's test figures at 0.5 and at the threshold of best validation accuracy (training
    sees half sacrum frames; the cohort ~13 %), and where it errs."""
    scores = score_classifier(model, data, "test")
    val = {t: score_classifier(model, data, "val", threshold=t).accuracy for t in THRESHOLDS}
    chosen = max(val, key=lambda t: (val[t], -t))
    tuned = score_classifier(model, data, "test", threshold=chosen)
    probability = frame_probabilities(model, data, "test")
    figures = {
        "accuracy": round(scores.accuracy, 3),
        "balanced_accuracy": round(scores.balanced_accuracy, 3),
        "precision": round(scores.precision, 3),
        "recall": round(scores.recall, 3),
        "val_threshold": chosen,
        "tuned_accuracy": round(tuned.accuracy, 3),
        "tuned_balanced_accuracy": round(tuned.balanced_accuracy, 3),
        "tuned_precision": round(tuned.precision, 3),
        "tuned_recall": round(tuned.recall, 3),
        "errors_at_0.5": error_breakdown(probability, test_fraction, 0.5),
        "errors_at_val_threshold": error_breakdown(probability, test_fraction, chosen),
    }
    return {prefix + k: v for k, v in figures.items()}


def spread_variants(base: Preset, args: argparse.Namespace) -> list[Preset]:
    """The preset once per spread asked for on the command line (the preset itself when none is)."""
    if args.variability:
        return [
            dataclasses.replace(base, anatomy_variability=v, imaging_variability=v) for v in args.variability
        ]
    if args.anatomy_variability:
        return [dataclasses.replace(base, anatomy_variability=v) for v in args.anatomy_variability]
    if args.imaging_variability:
        return [dataclasses.replace(base, imaging_variability=v) for v in args.imaging_variability]
    return [base]


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--preset", default="paper")
    spreads = parser.add_mutually_exclusive_group()
    spreads.add_argument("--variability", type=float, nargs="*", help="override both of the preset's spreads")
    spreads.add_argument(
        "--anatomy-variability", type=float, nargs="*", help="override the anatomical spread only"
    )
    spreads.add_argument(
        "--imaging-variability", type=float, nargs="*", help="override the imaging spread only"
    )
    parser.add_argument("--lstv", type=float, help="override the transitional-vertebra probability")
    parser.add_argument(
        "--signatures", type=json.loads, default={}, help="override SignatureRanges fields (JSON object)"
    )
    parser.add_argument("--subjects", type=int, default=34)
    parser.add_argument("--val", type=int, default=4)
    parser.add_argument("--test", type=int, default=5)
    parser.add_argument("--steps", type=int, default=SupervisedConfig().steps)
    parser.add_argument("--size", type=int, default=64)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--train", type=json.loads, default={}, help="override SupervisedConfig fields (JSON object)"
    )
    parser.add_argument("--cache", type=Path, help="keep rendered grids here and reuse them")
    parser.add_argument(
        "--band-only", action="store_true", help="only count the test bins near the label's threshold"
    )
    args = parser.parse_args()
    cv2.setNumThreads(1)
    torch.set_num_threads(1)
    base = get_preset(args.preset)
    if args.lstv is not None:
        base = dataclasses.replace(base, lstv_probability=args.lstv)
    if args.signatures:
        fields = {**dataclasses.asdict(base.signatures), **args.signatures}
        ranges: dict[str, Any] = {k: tuple(v) if isinstance(v, list) else v for k, v in fields.items()}
        base = dataclasses.replace(base, signatures=SignatureRanges(**ranges))
    for preset in spread_variants(base, args):
        result = {
            "preset": args.preset,
            "seed": args.seed,
            "steps": args.steps,
            "train": args.train,
            "anatomy_variability": preset.anatomy_variability,
            "imaging_variability": preset.imaging_variability,
            "lstv": preset.lstv_probability,
            "signatures": dataclasses.asdict(preset.signatures),
        }
        print(json.dumps(result | score(preset, args)), flush=True)


if __name__ == "__main__":
    main()
