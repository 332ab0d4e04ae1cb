"""Benchmark: how hard each preset makes telling sacrum frames from the look-alikes on unseen subjects.

    .venv/bin/python bench/difficulty.py --subjects 16 --test 4

Per preset, subjects are drawn as `sacrum-data synth` draws them; frames are rendered at every bin
centre of the 11 x 15 grid (three per bin, 1 mm apart) and labelled from the truth (sacrum under at
least 25 % of the aperture). A linear probe (logistic regression on 32 x 32 pixels, class-balanced)
is trained on the first subjects and scored on the unseen rest: balanced accuracy, sacrum recall and
look-alike specificity. A linear probe is no stop classifier (the paper's CNN reaches > 99 %), but it
ranks presets by how far simple intensity cues go.
"""

from __future__ import annotations

import argparse
import json

import cv2
import numpy as np
import numpy.typing as npt
import torch

from sacrum_data.synth.presets import PresetName, get_preset
from sacrum_data.synth.scene import subject_renderer


def render_subject(
    preset_name: str, seed: int, index: int
) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.bool_]]:
    """Frames (n, 32*32) at every bin centre of one subject and whether each shows the sacrum."""
    renderer, plan = subject_renderer(get_preset(preset_name), seed, index)
    images, labels = [], []
    for row in range(plan.n_sweeps):
        low = min(plan.y_start_mm[row], plan.y_end_mm[row])
        length = abs(plan.y_end_mm[row] - plan.y_start_mm[row])
        for col in range(15):
            centre = low + (col + 0.5) * length / 15
            label = renderer.truth_at(float(plan.x_mm[row]), centre, 0.0).f_sacrum >= 0.25
            for k, dy in enumerate((-1.0, 0.0, 1.0)):
                image, _ = renderer.render(
                    float(plan.x_mm[row]), centre + dy, 0.0, frame_key=row * 100 + col * 3 + k
                )
                small = cv2.resize(image, (32, 32), interpolation=cv2.INTER_AREA).astype(np.float32) / 255.0
                images.append(small.reshape(-1))
                labels.append(label)
    return np.asarray(images), np.asarray(labels)


def probe(
    train_x: npt.NDArray[np.float32],
    train_y: npt.NDArray[np.bool_],
    test_x: npt.NDArray[np.float32],
    test_y: npt.NDArray[np.bool_],
) -> dict[str, float]:
    """Class-balanced logistic regression; scores on the held-out subjects."""
    torch.manual_seed(0)
    mean, std = train_x.mean(0), train_x.std(0) + 1e-3
    x = torch.tensor((train_x - mean) / std)
    y = torch.tensor(train_y, dtype=torch.float32)
    weight = torch.where(y > 0, 0.5 / y.mean(), 0.5 / (1 - y.mean()))
    model = torch.nn.Linear(x.shape[1], 1)
    optimizer = torch.optim.LBFGS(model.parameters(), max_iter=200)

    def closure() -> torch.Tensor:
        optimizer.zero_grad()
        loss = torch.nn.functional.binary_cross_entropy_with_logits(model(x)[:, 0], y, weight=weight)
        loss = loss + 1e-3 * model.weight.pow(2).sum()
        loss.backward()  # type: ignore[no-untyped-call]
        return loss

    optimizer.step(closure)  # type: ignore[no-untyped-call]
    with torch.no_grad():
        predicted = model(torch.tensor((test_x - mean) / std))[:, 0].numpy() > 0
    recall = float(predicted[test_y].mean())
    specificity = float((~predicted[~test_y]).mean())
    return {
        "balanced_accuracy": round((recall + specificity) / 2, 3),
        "sacrum_recall": round(recall, 3),
        "lookalike_specificity": round(specificity, 3),
        "sacrum_fraction": round(float(test_y.mean()), 3),
    }


def main() -> None:
    """Score every preset (tiny aside) with the command line's cohort size."""
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--subjects", type=int, default=16)
    parser.add_argument("--test", type=int, default=4)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    cv2.setNumThreads(1)
    torch.set_num_threads(1)
    results = {}
    for preset in (PresetName.EASY, PresetName.PAPER, PresetName.HARD, PresetName.EXTREME):
        data = [render_subject(preset.value, args.seed, i) for i in range(args.subjects)]
        split = args.subjects - args.test
        train_x = np.concatenate([d[0] for d in data[:split]])
        train_y = np.concatenate([d[1] for d in data[:split]])
        test_x = np.concatenate([d[0] for d in data[split:]])
        test_y = np.concatenate([d[1] for d in data[split:]])
        results[preset.value] = probe(train_x, train_y, test_x, test_y)
        print(preset.value, json.dumps(results[preset.value]), flush=True)


if __name__ == "__main__":
    main()
