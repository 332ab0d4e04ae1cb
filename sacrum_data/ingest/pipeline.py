"""Ingest: compose the stages from a subject's raw recordings to its grid, and write the dataset.

A run keeps going past a subject that fails on bad input: every subject that ingests is staged to disk
as it finishes (the parent holds none of their grids) and all of them become one new version; the failed
ones are listed in the result and, not being in the dataset, are retried by the next run. `fail_fast`
stops at the first failure instead, and nothing is written. A bug (any other exception) stops the run.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from sacrum_data import __version__
from sacrum_data.dataset import SourceFile, source_files, source_hash, stage_subject, subjects_write
from sacrum_data.errors import ConfigError, GridError, RecordingError, SacrumDataError
from sacrum_data.ingest.clock.choice import (
    clock_is_estimated,
    latency_is_estimated,
    recorded_frame_times,
    time_frames,
)
from sacrum_data.ingest.decode import DecodedFrames, FrameRegion, decode_again, decode_frames, find_region
from sacrum_data.ingest.discover import FrameSourceKind, SubjectInputs, discover_subject, find_subject_folders
from sacrum_data.ingest.frame_poses import check_pose_coverage, interpolate_poses
from sacrum_data.ingest.grid import bin_order, place_frames, select_bin_frames
from sacrum_data.ingest.keep_frames import KeepFrames
from sacrum_data.ingest.probe_track import find_layout, read_probe_track
from sacrum_data.ingest.repeats import repeated_frames
from sacrum_data.ingest.report import (
    IngestResult,
    StagedOutcome,
    SubjectFailure,
    SubjectOutcome,
    SubjectReport,
)
from sacrum_data.ingest.settings import IngestConfig, Sampling, SubjectSettings, resolve
from sacrum_data.ingest.subject_rows import ingested_grid
from sacrum_data.ingest.sweeps import SweepLayout
from sacrum_data.parallel import run_each, run_parallel
from sacrum_data.records import BoolArray, Int64Array, PoseTrack, Progress
from sacrum_data.sources.frame_tables import read_frame_timestamps

logger = logging.getLogger(__name__)

HELD_FRAMES_BYTES = 512 * 2**20
"""Memory for the frames a decode keeps as cut out, resized only if a bin takes them (`frame_images`),
for an ingest with one worker: about 3,500 frames of a `paper` video, most of those it keeps. With
several workers none are held: with 128 MiB each, the `-j 2` tree of a 150-subject cohort peaked at
1,560 MiB, past the 1.5 GB the memory benchmark holds it under (docs/benchmarks.md). That was
before `parallel` trimmed the workers' freed memory between subjects (the tree holding none fell from
1,461 to 1,279 MiB); held shares were not measured again since."""
KEEP_MARGIN = 2
"""With frame times known before decoding, the decode keeps each bin's nearest KEEP_MARGIN x k frames
past those it takes for repeats: the bins choose among the distinct ones, known only after the decode
(a miss is decoded again)."""
LATENCY_KEEP_MARGIN = 3
"""KEEP_MARGIN where the grabber's latency is still to be estimated: the times known before decoding
assume a typical one (`LATENCY_GUESS_MS`), and 3 x k frames around it cover latencies from about 0 to
250 ms at 30 fps."""

__all__ = [
    "IngestConfig",
    "IngestResult",
    "SubjectFailure",
    "SubjectOutcome",
    "SubjectReport",
    "ingest_raw",
    "ingest_subject",
]


def ingest_subject(
    folder: Path,
    config: IngestConfig,
    progress: Callable[[int, int], None] | None = None,
    sources: tuple[SourceFile, ...] | None = None,
    held_bytes: int = HELD_FRAMES_BYTES,
) -> SubjectOutcome:
    """Turn one subject folder into its grid: poses, sweeps, frames, clock, bins.

    `sources` are the folder's input files with their hashes, when the caller has them already;
    `held_bytes` the memory the decode may hold kept frames in as cut out (`HELD_FRAMES_BYTES`).

    Raises:
        SacrumDataError: any problem with the recordings, naming the file and what to do.
    """
    inputs = discover_subject(folder)
    settings = resolve(config, inputs.session)
    with _region_found_aside(inputs) as region:
        track = read_probe_track(inputs, settings)
        layout = find_layout(inputs, track, settings)
        # A bad sidecar is reported before the long decode, not after it.
        stamps = read_frame_timestamps(inputs.timestamps) if inputs.timestamps is not None else None
        estimated = clock_is_estimated(inputs)
        known = recorded_frame_times(inputs, settings, stamps)
        margin = LATENCY_KEEP_MARGIN if latency_is_estimated(inputs, settings) else KEEP_MARGIN
        keep = _keep_rule(track, layout, known, settings, estimated, margin)
        found = region()
    decoded = decode_frames(
        inputs,
        config.frame_size_hw,
        progress,
        measure_shift=estimated,
        pose_transform=settings.pose_transform,
        keep=keep,
        region=found,
        held_bytes=held_bytes,
    )
    sync = time_frames(inputs, decoded, layout, settings, stamps, track)
    position, quat, valid = interpolate_poses(track, sync.frame_time_ns, int(config.max_pose_gap_ms * 1e6))
    n_outside, n_unposed = check_pose_coverage(
        track,
        sync.frame_time_ns,
        valid,
        max_pose_gap_ms=config.max_pose_gap_ms,
        max_unposed_fraction=config.max_unposed_fraction,
        frames=inputs.frames,
        poses=inputs.poses,
        method=sync.method.value,
    )
    placement = place_frames(layout, sync.frame_time_ns, position, valid, config.cols)
    repeated = repeated_frames(decoded.motion, scale_from=valid & (placement.row >= 0))
    try:
        selection = select_bin_frames(
            layout,
            placement,
            valid & ~repeated,
            settings.grid_config(),
            inputs.subject_id,
            repeats=valid & repeated,
        )
    except GridError as error:
        raise GridError(f"'{inputs.frames}': {error}") from error
    decoded = _with_chosen_images(inputs, settings, decoded, selection.frame)
    report = SubjectReport(
        subject_id=inputs.subject_id,
        n_video_frames=len(decoded.images),
        n_posed_frames=int(valid.sum()),
        n_outside_poses=n_outside,
        n_unposed_inside=n_unposed,
        sync=replace(sync, frame_time_ns=np.empty(0, dtype=np.int64)),
        n_sweeps=len(layout.sweeps),
        repeated_bins=int(selection.repeated.sum()),
        outside_bins=int(np.count_nonzero(selection.n_outside)),
        max_outside_mm=float(selection.outside_mm.max(initial=0.0)),
        crop=decoded.crop.as_list(),
        crop_detected=decoded.crop_detected,
        pose_source=track.source.label,
        pose_start_ns=int(track.timestamp_ns[0]),
        notes=tuple(track.notes) + layout.notes + sync.notes,
    )
    grid = ingested_grid(
        inputs,
        config,
        decoded=decoded,
        sync=sync,
        position_mm=position,
        quat_xyzw=quat,
        placement=placement,
        selection=selection,
        report=report,
        sources=sources if sources is not None else subject_sources(inputs),
    )
    return SubjectOutcome(grid, report)


@contextmanager
def _region_found_aside(inputs: SubjectInputs) -> Iterator[Callable[[], FrameRegion | None]]:
    """The ultrasound region of a video, found in a thread while the poses are read (both need the GIL
    for most of their work, so they overlap by 0.2-0.5 s at best; docs/decisions.md, "Ingest speed");
    within, a call gives it, or None for other sources, found by the decode."""
    if inputs.frame_kind is not FrameSourceKind.VIDEO:
        yield lambda: None
        return
    with ThreadPoolExecutor(1, thread_name_prefix="region") as pool:
        found = pool.submit(find_region, inputs)
        yield found.result


def _keep_rule(
    track: PoseTrack,
    layout: SweepLayout,
    known_ns: Int64Array | None,
    settings: SubjectSettings,
    estimated: bool,
    margin: int = KEEP_MARGIN,
) -> KeepFrames | None:
    """Which frames' images the decode keeps (`keep_frames`): with frame times known before decoding,
    each bin's nearest frames, `margin` times as many as it takes past those taken for repeats,
    so that the bins' own choice among the distinct ones, known only after the decode, finds them kept;
    with a clock to estimate, those near where the image slides; else all."""
    if known_ns is None:
        return KeepFrames(near_slide=True) if estimated else None
    config = settings.config
    position, _, valid = interpolate_poses(track, known_ns, int(config.max_pose_gap_ms * 1e6))
    placement = place_frames(layout, known_ns, position, valid, config.cols)
    on_sweeps: BoolArray = placement.row >= 0
    grid = settings.grid_config()
    if grid.sampling is not Sampling.NEAREST:
        return KeepFrames(candidates=on_sweeps, on_sweeps=on_sweeps)
    order = bin_order(layout, placement, valid, config.cols)
    return KeepFrames(order=order, margin=margin * grid.frames_per_bin, on_sweeps=on_sweeps)


def _with_chosen_images(
    inputs: SubjectInputs, settings: SubjectSettings, decoded: DecodedFrames, chosen: Int64Array
) -> DecodedFrames:
    """`decoded` with the images of every chosen frame: as decoded, or added from a second pass where the
    decode's guess (`keep_frames`) left out some chosen frame's image. That pass ends at the last frame
    missing (a miss costs the decode up to it, not a whole one)."""
    wanted = np.unique(chosen)
    missing = wanted[~decoded.images.holds(wanted)]
    if not len(missing):
        return decoded
    logger.info(
        "%s: %d chosen frames were not kept; decoding again for them", inputs.subject_id, len(missing)
    )
    for index, image in decode_again(inputs, decoded, missing, pose_transform=settings.pose_transform):
        decoded.images.add(index, image)
    return decoded


def subject_sources(inputs: SubjectInputs) -> tuple[SourceFile, ...]:
    """Every input file of a subject with its hash and size, paths relative to the subject folder."""
    return source_files(inputs.folder, inputs.files)


@dataclass(frozen=True)
class _IngestTask:
    """Ingest of one subject folder (and its hashed sources, if known) staged into the new version, as a
    task for the worker processes: the grid stays in the worker, only its report comes back."""

    config: IngestConfig
    staging: Path
    held_bytes: int
    """Each worker's memory for frames held as cut out (`HELD_FRAMES_BYTES`)."""

    def __call__(
        self, item: tuple[Path, tuple[SourceFile, ...] | None], progress: Callable[[int, int], None] | None
    ) -> StagedOutcome:
        folder, sources = item
        try:
            outcome = ingest_subject(folder, self.config, progress, sources, self.held_bytes)
        except OSError as error:  # an unreadable input file fails this subject, not the run
            raise RecordingError(f"cannot read '{folder}': {error}") from error
        return StagedOutcome(stage_subject(self.staging, outcome.grid), outcome.report)


def ingest_raw(
    raw: Path,
    out: Path,
    config: IngestConfig,
    *,
    jobs: int | None = None,
    force: bool = False,
    fail_fast: bool = False,
    on_progress: Progress | None = None,
) -> IngestResult:
    """Ingest every subject folder of `raw` into the dataset `out`; unchanged subjects are skipped.

    The subjects that ingest are written as one new version (`out` is replaced atomically); those that
    fail are left out and listed in the result's `failed`. With `fail_fast`, the first failure is raised
    and nothing is written.

    Raises:
        ConfigError: `out` lies inside `raw`.
        DatasetFormatError: `out` is something other than a dataset.
        DatasetLockedError: another process is writing `out`.
        OSError: `out` cannot be written (found before any subject is ingested).
        SacrumDataError: with `fail_fast`, the first subject's failure.
    """
    _refuse_out_inside(raw, out)
    folders = find_subject_folders(raw)
    with subjects_write(out) as write:
        known = write.source_hashes()
        hashed, failed = _hash_subjects(folders, force, fail_fast)
        todo = [f for f, s in hashed.items() if s is None or known.get(f.name) != source_hash(s)]
        skipped = tuple(f.name for f in hashed if f not in todo)
        run = run_parallel if fail_fast else run_each
        jobs = jobs or os.cpu_count() or 1
        held = HELD_FRAMES_BYTES if min(jobs, len(todo)) <= 1 else 0  # one worker: `run` stays in process
        outcomes = run(
            _IngestTask(config, write.staging, held),
            [(f, hashed[f]) for f in todo],
            [f.name for f in todo],
            jobs=jobs,
            on_progress=on_progress,
        )
        done = [o for o in outcomes if isinstance(o, StagedOutcome)]
        failed |= {
            f.name: str(o) for f, o in zip(todo, outcomes, strict=True) if isinstance(o, SacrumDataError)
        }
        failures = tuple(SubjectFailure(f.name, failed[f.name]) for f in folders if f.name in failed)
        if not done:
            return IngestResult(out, None, (), skipped, failed=failures)
        info = write.commit(
            [o.staged for o in done],
            parameters={"raw": str(raw), **config.parameters()},
            tool_version=__version__,
        )
    reports = tuple(o.report for o in done)
    return IngestResult(out, info.version, reports, skipped, info.labels_dropped, failures)


def _refuse_out_inside(raw: Path, out: Path) -> None:
    raw_path, out_path = raw.resolve(), out.resolve()
    if out_path == raw_path or raw_path in out_path.parents:
        raise ConfigError(
            f"--out '{out}' is inside the raw folder '{raw}', where the next run would take it for a "
            f"subject; write the dataset beside it, e.g. --out {raw.parent / 'grids'}"
        )


def _hash_subjects(
    folders: list[Path], force: bool, fail_fast: bool
) -> tuple[dict[Path, tuple[SourceFile, ...] | None], dict[str, str]]:
    """Each folder's input files with their hashes (None with --force: the workers hash them), and the
    folders that fail already here (no video, a bad session.yaml, an unreadable file) with the reason."""
    hashed: dict[Path, tuple[SourceFile, ...] | None] = {}
    failed: dict[str, str] = {}
    for folder in folders:
        try:
            try:
                hashed[folder] = None if force else subject_sources(discover_subject(folder))
            except OSError as error:
                raise RecordingError(f"cannot read '{folder}': {error}") from error
        except SacrumDataError as error:
            if fail_fast:
                raise
            failed[folder.name] = str(error)
    return hashed, failed
