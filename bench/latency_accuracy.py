"""Benchmark: the grabber's latency estimated from image motion against the synthetic truth.

    .venv/bin/python bench/latency_accuracy.py RAW [--subjects S01 S08] [--cache DIR]

RAW is a cohort made by `sacrum-data synth` (its `_truth/` beside the subjects). For each subject with a
timestamps sidecar, its video is decoded once (cached in --cache, shared with `sync_accuracy.py`), the
sidecar's clock built as ingest builds it, and the latency estimated:

- edges: `estimate_latency`, what ingest applies (the mean of the middle half of the sweeps' start and
  stop lags around the coarse lag), with its standard error and the edges it rests on; `median`: the
  median of the same lags;
- slide: `image_delay_ms`, where the image's slide puts the images (what `inspect` prints beside it).

The truth is how late a frame's recorded time is against the acquisition of the image it shows: the
grabber's latency plus, on average, half the scanner's frame period. Errors are estimate minus truth.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from sync_accuracy import read_subject

from sacrum_data.ingest.clock import (
    SyncConfig,
    SyncMethod,
    edge_corrections,
    image_delay_ms,
    sync_from_motion,
    sync_from_timestamps,
)
from sacrum_data.ingest.clock.latency import coarse_lag_ns, estimate_latency
from sacrum_data.ingest.discover import find_subject_folders
from sacrum_data.ingest.settings import IngestConfig
from sacrum_data.sources.frame_tables import read_frame_timestamps


def measure(folder: Path, truth_root: Path, cache: Path) -> tuple[str, float, dict[str, float], float, int]:
    """(subject, truth ms, {method: error ms}, the edge estimate's standard error, its edges)."""
    inputs, track, layout, motion = read_subject(folder, IngestConfig(), cache)
    assert inputs.timestamps is not None
    stamps = read_frame_timestamps(inputs.timestamps)
    recorded = sync_from_timestamps(motion.pts_ns, stamps, SyncMethod.TIMESTAMPS, layout)
    clock = json.loads((truth_root / inputs.subject_id / "subject.json").read_text())["clock"]
    truth_ms = (clock["latency_s"] + 0.5 / clock["scanner_rate_hz"]) * 1e3
    estimate = estimate_latency(recorded, motion.motion, layout)
    coarse_ns = coarse_lag_ns(recorded.frame_time_ns, motion.motion, layout)
    _, lags_ns = edge_corrections(recorded.frame_time_ns - coarse_ns, motion.motion, layout)
    errors = {
        "edges": (estimate.latency_ms if estimate.latency_ms is not None else np.nan) - truth_ms,
        "median": (float(np.median(lags_ns)) + coarse_ns) * 1e-6 - truth_ms if len(lags_ns) else np.nan,
    }
    slide = sync_from_motion(
        motion.pts_ns, motion.motion, layout, SyncConfig(accept_low_confidence=True), motion.shift_px, track
    )
    delay = image_delay_ms(recorded, slide, layout)
    errors["slide"] = (delay if delay is not None else np.nan) - truth_ms
    return inputs.subject_id, truth_ms, errors, estimate.error_ms, estimate.n_edges


def main() -> None:
    """Measure the sidecar subjects of the cohort given on the command line and print a table."""
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("raw", type=Path)
    parser.add_argument("--subjects", nargs="*", default=None)
    parser.add_argument("--cache", type=Path, default=Path("bench/out/sync-cache"))
    args = parser.parse_args()
    folders = [
        f
        for f in find_subject_folders(args.raw)
        if (args.subjects is None or f.name in args.subjects) and any(f.glob("*.timestamps.csv"))
    ]
    methods = ("edges", "median", "slide")
    header = " ".join(f"{m:>7}" for m in methods)
    print(f"{'subject':8} {'truth ms':>8} {header} {'se ms':>6} {'edges':>5}")
    table: dict[str, list[float]] = {m: [] for m in methods}
    for folder in folders:
        subject, truth_ms, errors, error_ms, n_edges = measure(folder, args.raw / "_truth", args.cache)
        for m in methods:
            table[m].append(errors[m])
        print(
            f"{subject:8} {truth_ms:8.1f} "
            + " ".join(f"{errors[m]:+7.1f}" for m in methods)
            + f" {error_ms:6.1f} {n_edges:5d}",
            flush=True,
        )
    for m in methods:
        e = np.asarray(table[m])
        found = e[np.isfinite(e)]
        if not found.size:
            continue
        print(
            f"{m}: {found.size} of {e.size} estimated; error rms {np.sqrt(np.mean(found**2)):.1f} ms, "
            f"mean {found.mean():+.1f}, worst {np.abs(found).max():.1f}"
        )


if __name__ == "__main__":
    main()
