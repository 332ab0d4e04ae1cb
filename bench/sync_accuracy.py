"""Benchmark: the clock estimated from image motion against the synthetic truth, per subject.

    .venv/bin/python bench/sync_accuracy.py RAW [--subjects S05 S07] [--all] [--cache DIR]

RAW is a cohort made by `sacrum-data synth` (its `_truth/` beside the subjects). Each subject timed
from image motion (no timestamps sidecar, no video_start_ns) is decoded once (cached in --cache),
its clock estimated as ingest does, and its frames placed and sampled into bins. `--all` also takes
the subjects with a sidecar, ignoring it. Printed per subject:

- offset: estimated minus true robot-clock time of the frame the offset is given at (the first frame
  timed inside the first sweep, `SyncResult.offset_frame`), ms and frames (1/30 s). An image-motion
  estimate aligns what the frames show, so the truth of a frame's time is when its image was acquired:
  its capture time less the grabber's latency and less the time the scanner's image had been on screen
  when it was grabbed (on average half the scanner's frame period); `-latency only` leaves the latter
  out. `at start`: the same at the video's first frame, which frames the grabber dropped before the
  offset frame (`pre-drops`, from the truth) make one frame late each: no image shows them.
- worst sweep: the largest median error of the frame times over the frames of one sweep, ms.
- frame error: median and 95th percentile of |frame time - true time| over the frames inside sweeps,
  ms (true time: capture less latency less half the scanner's frame period).
- in bin: the fraction of the sampled frames (11 x 15 x 5) whose true bin is the one they are stored in.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pandas as pd

from sacrum_data.ingest.clock import SyncConfig, SyncResult, sync_from_motion
from sacrum_data.ingest.decode import decode_frames
from sacrum_data.ingest.discover import SubjectInputs, discover_subject, find_subject_folders
from sacrum_data.ingest.frame_poses import interpolate_poses
from sacrum_data.ingest.grid import GridConfig, place_frames, select_bin_frames
from sacrum_data.ingest.probe_track import read_probe_track
from sacrum_data.ingest.repeats import repeated_frames
from sacrum_data.ingest.settings import IngestConfig, resolve
from sacrum_data.ingest.sweeps import SweepLayout, find_sweeps
from sacrum_data.records import PoseTrack

FRAME_MS = 1000.0 / 30


@dataclass(frozen=True)
class Motion:
    """What the estimate reads from a decoded video; arrays (N,)."""

    pts_ns: npt.NDArray[np.int64]
    motion: npt.NDArray[np.float64]
    shift_px: npt.NDArray[np.float64]


@dataclass(frozen=True)
class Accuracy:
    """One subject's estimate against its truth."""

    subject_id: str
    offset_frame: int
    offset_ms: float
    offset_latency_only_ms: float
    start_offset_ms: float
    dropped_before_offset_frame: int
    worst_sweep_ms: float
    frame_error_ms: float
    frame_error_p95_ms: float
    in_bin: float
    confidence: float


def read_motion(inputs: SubjectInputs, config: IngestConfig, cache: Path) -> Motion:
    """Decode once; later runs read the cached signals."""
    video = inputs.frames
    path = cache / f"{inputs.subject_id}-{video.stat().st_size}.npz"
    if not path.exists():
        decoded = decode_frames(inputs, config.frame_size_hw, measure_shift=True)
        cache.mkdir(parents=True, exist_ok=True)
        np.savez(
            path,
            pts_ns=decoded.pts_ns,
            motion=decoded.motion,
            shift_px=decoded.shift_px,
        )
    with np.load(path) as saved:
        return Motion(saved["pts_ns"], saved["motion"], saved["shift_px"])


def read_subject(
    folder: Path, config: IngestConfig, cache: Path
) -> tuple[SubjectInputs, PoseTrack, SweepLayout, Motion]:
    """A subject's inputs, probe track, sweeps and (cached) decoded motion, as ingest reads them."""
    inputs = discover_subject(folder)
    settings = resolve(config, inputs.session)
    track = read_probe_track(inputs, settings)
    layout = find_sweeps(track, settings.sweep_config())
    return inputs, track, layout, read_motion(inputs, config, cache)


def measure(folder: Path, truth_root: Path, cache: Path) -> Accuracy:
    """Estimate one subject's clock from image motion and compare it with the truth."""
    config = IngestConfig()
    inputs, track, layout, motion = read_subject(folder, config, cache)
    sync = sync_from_motion(
        motion.pts_ns, motion.motion, layout, SyncConfig(accept_low_confidence=True), motion.shift_px, track
    )
    truth = pd.read_parquet(truth_root / inputs.subject_id / "frames.parquet")
    clock = json.loads((truth_root / inputs.subject_id / "subject.json").read_text())["clock"]
    hold_ns = 0.5e9 / clock["scanner_rate_hz"]
    shown_ns = truth.capture_ns.to_numpy() - clock["latency_s"] * 1e9 - hold_ns
    error_ms = (sync.frame_time_ns - shown_ns) * 1e-6
    frame = sync.offset_frame
    # The offset is the frame's time less its presentation time, so its error is the frame's time error.
    assert sync.offset_ns == sync.frame_time_ns[frame] - motion.pts_ns[frame]
    sweep = truth.sweep.to_numpy()
    return Accuracy(
        inputs.subject_id,
        frame,
        float(error_ms[frame]),
        float(error_ms[frame]) - hold_ns * 1e-6,
        float(error_ms[0]),
        int(truth.dropped_before.to_numpy()[: frame + 1].sum()),
        max((float(np.median(error_ms[sweep == row])) for row in range(len(layout.sweeps))), key=abs),
        float(np.median(np.abs(error_ms[sweep >= 0]))),
        float(np.percentile(np.abs(error_ms[sweep >= 0]), 95)),
        _in_true_bin(inputs, layout, track, sync, motion, truth, config),
        sync.confidence,
    )


def _in_true_bin(
    inputs: SubjectInputs,
    layout: SweepLayout,
    track: PoseTrack,
    sync: SyncResult,
    motion: Motion,
    truth: pd.DataFrame,
    config: IngestConfig,
) -> float:
    """Sample the bins as ingest does and count the frames stored in their true bin."""
    position, _, valid = interpolate_poses(track, sync.frame_time_ns, int(config.max_pose_gap_ms * 1e6))
    placement = place_frames(layout, sync.frame_time_ns, position, valid, config.cols)
    grid = GridConfig(config.cols, config.frames_per_bin, config.sampling, allow_repeat=True)
    repeated = repeated_frames(motion.motion, scale_from=valid & (placement.row >= 0))  # as ingest does
    selection = select_bin_frames(layout, placement, valid & ~repeated, grid, inputs.subject_id)
    rows, cols, k = selection.frame.shape
    row = np.broadcast_to(np.arange(rows)[:, None, None], (rows, cols, k))
    col = np.broadcast_to(np.arange(cols)[None, :, None], (rows, cols, k))
    frames = selection.frame.ravel()
    same = (truth.sweep.to_numpy()[frames] == row.ravel()) & (truth.col.to_numpy()[frames] == col.ravel())
    return float(same.mean())


def main() -> None:
    """Measure the subjects of the cohort given on the command line and print a table."""
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("raw", type=Path)
    parser.add_argument("--subjects", nargs="*", default=None)
    parser.add_argument("--all", action="store_true", help="Also subjects with a sidecar (ignored).")
    parser.add_argument("--cache", type=Path, default=Path("bench/out/sync-cache"))
    args = parser.parse_args()
    folders = [
        f
        for f in find_subject_folders(args.raw)
        if (args.subjects is None or f.name in args.subjects)
        and (args.all or not any(f.glob("*.timestamps.csv")))
    ]
    print(
        f"{'subject':8} {'frame':>5} {'offset ms':>9} {'frames':>6} {'-latency only':>13} {'at start':>8} "
        f"{'pre-drops':>9} {'worst sweep':>11} {'median':>6} {'p95':>6} {'in bin':>7} {'conf':>5}"
    )
    results = []
    for folder in folders:
        a = measure(folder, args.raw / "_truth", args.cache)
        results.append(a)
        print(
            f"{a.subject_id:8} {a.offset_frame:5d} {a.offset_ms:9.1f} {a.offset_ms / FRAME_MS:6.2f} "
            f"{a.offset_latency_only_ms:13.1f} {a.start_offset_ms:8.1f} {a.dropped_before_offset_frame:9d} "
            f"{a.worst_sweep_ms:11.1f} {a.frame_error_ms:6.1f} {a.frame_error_p95_ms:6.1f} {a.in_bin:7.1%} "
            f"{a.confidence:5.2f}",
            flush=True,
        )
    within = sum(abs(a.offset_ms) < FRAME_MS for a in results)
    worst = max(abs(a.offset_ms) for a in results)
    at_start = sum(abs(a.start_offset_ms) < FRAME_MS for a in results)
    sweeps_within = sum(abs(a.worst_sweep_ms) < FRAME_MS for a in results)
    in_bin = sum(a.in_bin >= 0.98 for a in results)
    print(
        f"offset within one frame: {within} of {len(results)} (worst {worst:.1f} ms; at the video's start "
        f"{at_start}); every sweep within "
        f"one frame: {sweeps_within}; >= 98 % in their true bin: {in_bin} "
        f"(lowest {min(a.in_bin for a in results):.1%})"
    )


if __name__ == "__main__":
    main()
