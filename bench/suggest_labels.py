"""Benchmark: label suggestions from a stop classifier trained on the first labelled subjects.

    .venv/bin/sacrum-data synth /tmp/suggest-bench/raw --subjects 16 --preset easy --seed 7
    .venv/bin/python bench/suggest_labels.py --raw /tmp/suggest-bench/raw --work /tmp/suggest-bench --train 10

The cohort is ingested into WORK/grids (unlabelled, as a lab has it before labelling). A hard-linked copy,
WORK/grids-truth, is labelled from the hidden truth (`label --from-truth`) and split: the first TRAIN - 2
subjects train, the next 2 validate (model selection), the rest are the ones to suggest. The stop
classifier of `sacrum-train classifier` is trained there (WORK/run), `sacrum-train predict` scores every
bin of WORK/grids, and the suggestions (P(sacrum) >= threshold, P the mean over the bin's frames) of the
suggested subjects are compared with the truth per bin: precision and recall of the sacrum bins.

Clicks to reach the truth (the page's click model): without suggestions, one click per sacrum bin (every
bin starts not sacrum); with them, one click on "accept" plus one per bin the suggestion got wrong
(a false positive or a false negative). Finally `label --suggest --accept-above` labels a copy
(WORK/grids-suggested) and `info` counts its labels.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from sacrum_data.dataset import open_dataset
from sacrum_data.ingest.settings import parse_size_hw
from sacrum_data.labels import (
    LabelMode,
    LabelRequest,
    SplitRequest,
    label_dataset,
    read_suggestions,
    read_truth_labels,
    split_dataset,
)
from sacrum_train.config import SupervisedConfig
from sacrum_train.predict import predict_dataset
from sacrum_train.workflow import train_classifier

BIN = Path(sys.executable).parent
THRESHOLDS = (0.3, 0.5, 0.7, 0.9)


def run(*args: str | Path) -> str:
    """A sacrum-data command; its output."""
    done = subprocess.run(
        [str(BIN / "sacrum-data"), *map(str, args)], capture_output=True, text=True, check=True
    )
    return done.stdout


def linked_copy(source: Path, target: Path) -> None:
    """A copy of a dataset whose files are hard links (dataset writes replace files, never edit them)."""
    if not target.exists():
        shutil.copytree(source, target, copy_function=os.link)


def truth_goals(truth: Path, grids: Path) -> dict[str, np.ndarray[Any, Any]]:
    """subject -> bool [rows, cols] sacrum bins, from the hidden truth as `--from-truth` reads it."""
    dataset = open_dataset(grids)
    labels, _ = read_truth_labels(truth, dataset, None)
    rows, cols, _ = dataset.grid_shape
    goals: dict[str, np.ndarray[Any, Any]] = {}
    for label in labels:
        goals.setdefault(label.subject_id, np.zeros((rows, cols), bool))[label.row, label.col] = bool(
            label.is_sacrum
        )
    return goals


def agreement(
    suggested: dict[str, np.ndarray[Any, Any]], goals: dict[str, np.ndarray[Any, Any]]
) -> dict[str, Any]:
    """Per-bin precision and recall over the subjects, and the clicks with and without suggestions."""
    tp = fp = fn = 0
    clicks_without = clicks_with = clicks_best = 0
    per_subject = []
    for sid, guess in suggested.items():
        truth = goals[sid]
        s_tp, s_fp, s_fn = (
            int((guess & truth).sum()),
            int((guess & ~truth).sum()),
            int((~guess & truth).sum()),
        )
        without, with_ = int(truth.sum()), 1 + s_fp + s_fn
        tp, fp, fn = tp + s_tp, fp + s_fp, fn + s_fn
        clicks_without, clicks_with, clicks_best = (
            clicks_without + without,
            clicks_with + with_,
            clicks_best + min(without, with_),
        )
        per_subject.append(
            {"subject": sid, "tp": s_tp, "fp": s_fp, "fn": s_fn, "without": without, "with": with_}
        )
    return {
        "subjects": len(suggested),
        "tp": tp,
        "fp": fp,
        "fn": fn,
        "precision": tp / max(tp + fp, 1),
        "recall": tp / max(tp + fn, 1),
        "clicks_without": clicks_without,
        "clicks_with": clicks_with,
        "clicks_best_of_both": clicks_best,
        "per_subject": per_subject,
    }


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--raw", type=Path, required=True, help="A synthetic cohort (sacrum-data synth).")
    parser.add_argument(
        "--work", type=Path, required=True, help="Folder for the datasets, the run, the table."
    )
    parser.add_argument(
        "--train", type=int, default=10, help="Labelled subjects to learn from (train + 2 val)."
    )
    parser.add_argument(
        "--steps", type=int, default=4000, help="Classifier updates (sacrum-train's default)."
    )
    parser.add_argument("--image-size", default="64x64")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--jobs", type=int, default=2, help="Ingest worker processes.")
    args = parser.parse_args()
    work: Path = args.work
    grids, labelled, suggested_copy = work / "grids", work / "grids-truth", work / "grids-suggested"
    timings: dict[str, float] = {}

    started = time.perf_counter()
    if not (grids / "dataset.json").exists():
        run("ingest", args.raw, "--out", grids, "-q", "-j", args.jobs)
    timings["ingest_s"] = time.perf_counter() - started
    ids = open_dataset(grids).subject_ids
    if args.train < 3 or args.train >= len(ids):
        raise SystemExit(f"--train must be 3..{len(ids) - 1} for {len(ids)} subjects")
    val, rest = ids[args.train - 2 : args.train], ids[args.train :]

    linked_copy(grids, labelled)
    truth = args.raw / "_truth"
    if open_dataset(labelled).bins.is_sacrum.isna().any():
        label_dataset(labelled, LabelRequest(LabelMode.TRUTH, path=truth))
        split_dataset(labelled, SplitRequest(val=tuple(val), test=tuple(rest)))

    started = time.perf_counter()
    config = SupervisedConfig(steps=args.steps, image_size=parse_size_hw(args.image_size), seed=args.seed)
    trained = train_classifier(labelled, work / "run", config, stop=True, force=True)
    timings["train_s"] = time.perf_counter() - started

    started = time.perf_counter()
    written = predict_dataset(work / "run", grids, work / "probs.parquet")
    timings["predict_s"] = time.perf_counter() - started

    suggestions = read_suggestions(written.path, open_dataset(grids))
    goals = truth_goals(truth, grids)
    by_threshold = {
        f"{t:g}": agreement({sid: suggestions.subjects[sid].probability >= t for sid in rest}, goals)
        for t in sorted({*THRESHOLDS, written.threshold})
    }
    entropy = {sid: suggestions.subjects[sid].entropy_bits for sid in rest}

    linked_copy(grids, suggested_copy)
    if open_dataset(suggested_copy).bins.is_sacrum.isna().all():
        run("label", suggested_copy, "--from-truth", truth, "--annotator", "first-labelled")  # the first N
        for sid in rest:
            run("label", suggested_copy, "--subject", sid, "--clear")
        run("label", suggested_copy, "--suggest", written.path, "--accept-above", f"{written.threshold:g}")
    info = next(line.strip() for line in run("info", suggested_copy).splitlines() if "labels:" in line)

    results = {
        "subjects": len(ids),
        "train": list(ids[: args.train - 2]),
        "val": list(val),
        "suggested": list(rest),
        "run_id": written.run_id,
        "threshold": written.threshold,
        "classifier_test_frames": trained.test.get("classifier", {}),
        "by_threshold": by_threshold,
        "entropy_bits": entropy,
        "timings": timings,
        "predict": {"bins": written.n_bins, "wall_s": written.wall_s},
        "info_labels_line": info,
    }
    (work / "suggest_results.json").write_text(json.dumps(results, indent=2) + "\n", encoding="utf-8")
    print(
        f"{len(ids)} subjects: {args.train - 2} train, {len(val)} val, {len(rest)} suggested; "
        f"{written.run_id}"
    )
    print("| threshold | precision | recall | FP | FN | clicks without | clicks with | best of both |")
    print("|---|---|---|---|---|---|---|---|")
    for t, a in by_threshold.items():
        print(
            f"| {t} | {a['precision']:.3f} | {a['recall']:.3f} | {a['fp']} | {a['fn']} "
            f"| {a['clicks_without']} | {a['clicks_with']} | {a['clicks_best_of_both']} |"
        )
    print(f"timings: {', '.join(f'{k} {v:.0f}' for k, v in timings.items())}; predict {written.wall_s:.1f} s")
    print(info)


if __name__ == "__main__":
    main()
