"""Predictions tables for the suggestion tests, written without torch as `sacrum-train predict` writes them
(the columns of docs/labels.md), from chosen probabilities."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pandas as pd

from sacrum_data.dataset import open_dataset

RUN_ID = "classifier-test@0123abcd"


def probabilities_with(
    shape: tuple[int, int], sacrum: Mapping[tuple[int, int], float], background: float = 0.05
) -> npt.NDArray[np.float64]:
    """[rows, cols] P(sacrum): `background` everywhere, the given values at the given bins."""
    p = np.full(shape, background)
    for (row, col), value in sacrum.items():
        p[row, col] = value
    return p


def write_predictions(
    path: Path,
    grids: Path,
    probabilities: Mapping[str, npt.NDArray[np.float64]],
    *,
    run_id: str = RUN_ID,
    threshold: float = 0.5,
) -> Path:
    """A predictions table at `path` for the subjects given (each [rows, cols]), hashed as `grids` is now."""
    dataset = open_dataset(grids)
    frames: list[pd.DataFrame] = []
    for sid, p in probabilities.items():
        rows, cols = p.shape
        row, col = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
        entry = dataset.manifest["files"].get(f"frames/{sid}.npz", {"sha256": "0" * 64})
        frames.append(
            pd.DataFrame(
                {
                    "subject_id": sid,
                    "row": row.ravel().astype(np.int16),
                    "col": col.ravel().astype(np.int16),
                    "p_sacrum": p.ravel(),
                    "p_sacrum_min": p.ravel(),
                    "p_sacrum_max": p.ravel(),
                    "n_frames": np.int16(dataset.grid_shape.frames_per_bin),
                    "run_id": run_id,
                    "threshold": threshold,
                    "frames_sha256": entry["sha256"],
                }
            )
        )
    path.parent.mkdir(parents=True, exist_ok=True)
    pd.concat(frames, ignore_index=True).to_parquet(path, index=False)
    return path
