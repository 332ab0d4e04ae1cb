"""Tiny grid datasets for the dataset tests: 3 x 4 bins of 2 frames, 8 x 6 pixels, built in memory."""

from __future__ import annotations

import datetime as dt
import hashlib
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from sacrum_data.dataset import SourceFile, SubjectGrid, write_subjects
from sacrum_data.dataset.hashing import dump_manifest, hash_content, hash_file, hash_manifest

ROWS, COLS, K, HEIGHT, WIDTH = 3, 4, 2, 8, 6
TOOL_VERSION = "0.1.0-test"
INGESTED_AT = dt.datetime(2025, 1, 2, 3, 4, 5, tzinfo=dt.UTC)

GridFactory = Callable[..., SubjectGrid]


def build_grid(
    subject_id: str,
    *,
    seed: int = 0,
    source_hash: str | None = None,
    shape: tuple[int, int, int, int, int] = (ROWS, COLS, K, HEIGHT, WIDTH),
) -> SubjectGrid:
    """A complete, valid grid for one subject; the same arguments give the same grid."""
    rows, cols, k = shape[:3]
    rng = np.random.default_rng(seed)
    frames = rng.integers(0, 256, size=shape, dtype=np.uint8)
    row, col = (a.ravel() for a in np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij"))
    n_bins = rows * cols
    bins = pd.DataFrame(
        {
            "row": row.astype(np.int16),
            "col": col.astype(np.int16),
            "center_x_mm": row * 10.0,
            "center_y_mm": col * 5.0 + seed,
            "center_z_mm": np.zeros(n_bins),
            "n_candidates": np.full(n_bins, 7, dtype=np.int32),
            "repeated": np.zeros(n_bins, dtype=bool),
        }
    )
    frame_row, frame_col, slot = (
        a.ravel() for a in np.meshgrid(np.arange(rows), np.arange(cols), np.arange(k), indexing="ij")
    )
    n_frames = n_bins * k
    frame_rows = pd.DataFrame(
        {
            "row": frame_row.astype(np.int16),
            "col": frame_col.astype(np.int16),
            "slot": slot.astype(np.int8),
            "source_frame_index": np.arange(n_frames, dtype=np.int64),
            "timestamp_ns": np.arange(n_frames, dtype=np.int64) * 33_000_000,
            "x_mm": rng.normal(size=n_frames),
            "y_mm": rng.normal(size=n_frames),
            "z_mm": rng.normal(size=n_frames),
            "qx": np.zeros(n_frames),
            "qy": np.zeros(n_frames),
            "qz": np.zeros(n_frames),
            "qw": np.ones(n_frames),
            "sweep_index": frame_row.astype(np.int16),
            "along_sweep_mm": frame_col * 5.0,
            "distance_to_center_mm": rng.uniform(size=n_frames),
        }
    )
    source_hash = source_hash or hashlib.sha256(f"{subject_id}-{seed}".encode()).hexdigest()
    subject = {
        "source": subject_id,
        "n_video_frames": 100,
        "n_posed_frames": 98,
        "n_dropped_no_pose": 2,
        "n_sweeps": rows,
        "frames_per_bin_repeated": 0,
        "sync_method": "timestamps",
        "sync_offset_ns": 12_345,
        "sync_residual_ms": 1.5,
        "sync_confidence": 0.9,
        "crop": [1, 2, 30, 40],
        "flags": [],
        "ingested_at": INGESTED_AT,
    }
    source = SourceFile(f"{subject_id}/capture.mp4", hashlib.sha256(subject_id.encode()).hexdigest(), 1234)
    return SubjectGrid(
        subject_id,
        frames,
        subject,
        bins,
        frame_rows,
        (source,),
        source_hash,
        {"seed": seed, "raw": Path("raw")},
    )


def write_tiny(root: Path, subject_ids: tuple[str, ...] = ("S01", "S02")) -> None:
    """A dataset of the given subjects at `root`."""
    write_subjects(
        root,
        [build_grid(sid, seed=i) for i, sid in enumerate(subject_ids)],
        parameters={"preset": "test"},
        tool_version=TOOL_VERSION,
    )


@pytest.fixture
def tiny(tmp_path: Path) -> Path:
    """A two-subject dataset, written fresh for each test."""
    root = tmp_path / "grids"
    write_tiny(root)
    return root


def read_all_bytes(root: Path) -> dict[str, bytes]:
    """Every file under a folder, by relative path (to compare a dataset before and after)."""
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def rewrite_manifest(root: Path, edit: Callable[[dict[str, Any]], None] | None = None) -> None:
    """Apply `edit` to dataset.json, then make its hashes agree with the files again (as a writer would).

    Lets a test change one thing (a shape, a table) while every hash stays consistent, so that the
    problem validate reports is that one thing.
    """
    path = root / "dataset.json"
    manifest = json.loads(path.read_text())
    if edit is not None:
        edit(manifest)
    data_files = [p for p in sorted(root.rglob("*")) if p.is_file() and p.name != "dataset.json"]
    manifest["files"] = {
        p.relative_to(root).as_posix(): {"sha256": hash_file(p), "bytes": p.stat().st_size}
        for p in data_files
    }
    manifest["dataset_version"] = hash_content({k: v["sha256"] for k, v in manifest["files"].items()})
    manifest["history"][-1]["version"] = manifest["dataset_version"]
    manifest["manifest_sha256"] = hash_manifest(manifest)
    path.write_text(dump_manifest(manifest))
