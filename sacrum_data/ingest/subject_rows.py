"""An ingested subject as the dataset's rows: its chosen frames, bins and subjects row (`dataset.rows`)."""

from __future__ import annotations

from sacrum_data.dataset import BinRows, FrameRows, SourceFile, SubjectGrid, SubjectRow, subject_grid
from sacrum_data.ingest.clock.result import SyncConfig, SyncMethod, SyncResult
from sacrum_data.ingest.decode import DecodedFrames
from sacrum_data.ingest.discover import SubjectInputs
from sacrum_data.ingest.grid import BinSelection, FramePlacement
from sacrum_data.ingest.report import SubjectReport
from sacrum_data.ingest.settings import IngestConfig
from sacrum_data.records import Float64Array


def ingested_grid(
    inputs: SubjectInputs,
    config: IngestConfig,
    *,
    decoded: DecodedFrames,
    sync: SyncResult,
    position_mm: Float64Array,
    quat_xyzw: Float64Array,
    placement: FramePlacement,
    selection: BinSelection,
    report: SubjectReport,
    sources: tuple[SourceFile, ...],
) -> SubjectGrid:
    """The subject's frames and table rows, as the dataset writer takes them.

    Args:
        inputs: the subject's files.
        config: what ingest was told (stored in the provenance).
        decoded: every frame, cropped and resized.
        sync: the frames' clock.
        position_mm: (N, 3) and quat_xyzw: (N, 4), every frame's pose (NaN without).
        placement: where each frame lies on the grid.
        selection: the frames chosen for every bin.
        report: what ingest found (counts, crop, notes).
        sources: the subject's input files with their hashes.
    """
    index = selection.frame  # [rows, cols, k] indices into the decoded frames
    rows, cols, k = index.shape
    frames = decoded.images.stack(index.reshape(-1)).reshape(rows, cols, k, *config.frame_size_hw)
    bins = BinRows(
        selection.center_mm,
        selection.n_candidates,
        selection.repeated,
        frames_outside=selection.n_outside,
        outside_mm=selection.outside_mm,
    )
    frame_rows = FrameRows(
        source_frame_index=index if decoded.source_index is None else decoded.source_index[index],
        timestamp_ns=sync.frame_time_ns[index],
        position_mm=position_mm[index],
        quat_xyzw=quat_xyzw[index],
        sweep_index=placement.row[index],
        along_sweep_mm=placement.arc_mm[index],
        distance_to_center_mm=selection.distance_mm,
    )
    subject = SubjectRow(
        source=inputs.folder.name,
        n_video_frames=report.n_video_frames,
        n_posed_frames=report.n_posed_frames,
        n_dropped_no_pose=report.n_outside_poses + report.n_unposed_inside,
        n_sweeps=report.n_sweeps,
        frames_per_bin_repeated=report.repeated_bins,
        sync_method=sync.method.value,
        sync_offset_ns=sync.offset_ns,
        sync_residual_ms=sync.residual_ms,
        sync_confidence=sync.confidence,
        crop=report.crop,
        flags=subject_flags(report, sync, config),
    )
    parameters = {**config.parameters(), "pose_source": report.pose_source, "notes": list(report.notes)}
    return subject_grid(inputs.subject_id, frames, subject, bins, frame_rows, sources, parameters)


def subject_flags(report: SubjectReport, sync: SyncResult, config: IngestConfig) -> list[str]:
    """The subjects row's flags: repeated frames, frames past a bin's edge, an estimated (or weak)
    clock or latency, gaps in the poses."""
    flags = []
    if report.repeated_bins:
        flags.append("repeated-frames")
    if report.outside_bins:
        flags.append("frames-past-edge")
    if sync.method == SyncMethod.IMAGE_MOTION:
        flags.append("clock-estimated")
        if config.accept_sync and sync.confidence < SyncConfig().min_confidence:
            flags.append("clock-low-confidence")
    elif sync.latency_estimated:
        flags.append("latency-estimated")
    if report.n_unposed_inside:
        flags.append("pose-gaps")
    return flags
