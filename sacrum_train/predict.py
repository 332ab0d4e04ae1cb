"""Label suggestions: a run's stop classifier's P(sacrum) for every bin of a dataset, as a Parquet table.

`sacrum-train predict RUN GRIDS` writes the table that `sacrum-data label --suggest` reads (sacrum_data
never imports torch). One row per (subject, row, col); `p_sacrum` is the mean over the bin's stored
frames of the classifier's P(sacrum) of each frame, at the run's training size. The columns are in
docs/labels.md ("The predictions table").
"""

from __future__ import annotations

import datetime as dt
import json
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pyarrow as pa
import pyarrow.parquet as pq
import torch

from sacrum_data import open_dataset
from sacrum_data.dataset import Dataset, hash_file
from sacrum_train.agents import sacrum_probability
from sacrum_train.config import AgentKind, resolve_device
from sacrum_train.data import resize_frames
from sacrum_train.errors import CheckpointError
from sacrum_train.models import FrameClassifier
from sacrum_train.runs import RunFolder
from sacrum_train.workflow import STOP_CLASSIFIER_FILE, load_stop_classifier

logger = logging.getLogger(__name__)

PREDICTIONS_FORMAT = "sacrum-nav-predictions"
PREDICTIONS_FORMAT_VERSION = 1
PREDICTIONS_DIR = "predictions"
"""RUN/predictions/<dataset folder name>.parquet: the default --out, where `label --suggest RUN` looks."""
DEFAULT_THRESHOLD = 0.5
"""The threshold of a run that chose none (a classifier run: its training scores frames at 0.5)."""
METADATA_KEY = b"sacrum_nav"

SCHEMA = pa.schema(
    [
        pa.field("subject_id", pa.string(), nullable=False),
        pa.field("row", pa.int16(), nullable=False),
        pa.field("col", pa.int16(), nullable=False),
        pa.field("p_sacrum", pa.float64(), nullable=False),
        pa.field("p_sacrum_min", pa.float64(), nullable=False),
        pa.field("p_sacrum_max", pa.float64(), nullable=False),
        pa.field("n_frames", pa.int16(), nullable=False),
        pa.field("run_id", pa.string(), nullable=False),
        pa.field("threshold", pa.float64(), nullable=False),
        pa.field("frames_sha256", pa.string(), nullable=False),
    ]
)
"""The predictions table, format version 1 (docs/labels.md)."""


@dataclass(frozen=True)
class StopModel:
    """A run's stop classifier, ready to score frames, and what identifies it."""

    classifier: FrameClassifier
    run: RunFolder
    run_id: str
    """The run folder's name and the first 8 hex digits of the classifier checkpoint's sha256."""
    threshold: float
    threshold_source: str
    """'tuned' (MS-DQN chose it on the validation subjects), 'config' (MS-DQN, as configured) or
    'default' (a classifier run: DEFAULT_THRESHOLD)."""
    image_size: tuple[int, int]


@dataclass(frozen=True)
class Predictions:
    """What `predict_dataset` wrote."""

    path: Path
    run_id: str
    threshold: float
    n_subjects: int
    n_bins: int
    wall_s: float


def load_stop_model(run_path: Path | str, device: str = "cpu") -> StopModel:
    """The stop classifier of a `classifier` run (its best model) or of an `ms-dqn` run (the copy it
    navigated with), with the run's threshold.

    Raises:
        CheckpointError: not a run folder, a run of another kind, or a checkpoint that does not load.
    """
    run = RunFolder.open(run_path)
    config = run.info["config"]
    if run.kind == AgentKind.CLASSIFIER:
        checkpoint = run.checkpoint_path("best")
        threshold, source = DEFAULT_THRESHOLD, "default"
    elif run.kind == AgentKind.MS_DQN:
        checkpoint = run.path / "checkpoints" / STOP_CLASSIFIER_FILE
        threshold = float(config.get("stop_threshold", DEFAULT_THRESHOLD))
        source = "tuned" if config.get("tune_stop_threshold", False) else "config"
    else:
        raise CheckpointError(
            f"'{run.path}' is a {run.kind} run, which has no stop classifier: give a classifier or ms-dqn "
            "run."
        )
    if not checkpoint.is_file():
        raise CheckpointError(f"The run '{run.path}' has no stop classifier at '{checkpoint}'.")
    size = tuple(run.info.get("dataset", {}).get("image_size") or config.get("image_size", ()))
    if len(size) != 2:
        raise CheckpointError(f"'{run.path / 'run.json'}' does not say the image size the run trained at.")
    classifier = load_stop_classifier(checkpoint, device)
    run_id = f"{run.path.resolve().name}@{hash_file(checkpoint)[:8]}"
    return StopModel(classifier, run, run_id, threshold, source, (int(size[0]), int(size[1])))


def frame_probabilities(
    classifier: FrameClassifier, frames: npt.NDArray[np.uint8], device: str, batch: int = 512
) -> npt.NDArray[np.float64]:
    """P(sacrum) of every frame, [...] of frames uint8 [..., H, W] (already at the classifier's size)."""
    flat = torch.from_numpy(np.ascontiguousarray(frames.reshape(-1, 1, *frames.shape[-2:])))
    out = []
    for start in range(0, len(flat), batch):
        out.append(sacrum_probability(classifier, flat[start : start + batch].to(device)).double().cpu())
    return torch.cat(out).numpy().reshape(frames.shape[:-2])


def frames_sha256(dataset: Dataset, subject_id: str) -> str:
    """The sha256 the manifest records for the subject's frames file (docs/format.md: frames/<id>.npz)."""
    return str(dataset.manifest["files"][f"frames/{subject_id}.npz"]["sha256"])


def subject_table(model: StopModel, dataset: Dataset, subject_id: str, device: str) -> pa.Table:
    """One subject's rows of the predictions table."""
    frames = resize_frames(np.asarray(dataset.load_frames(subject_id)), model.image_size)
    p = frame_probabilities(model.classifier, frames, device)  # [rows, cols, k]
    rows, cols, k = p.shape
    row, col = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
    n = rows * cols
    columns = {
        "subject_id": [subject_id] * n,
        "row": row.ravel().astype(np.int16),
        "col": col.ravel().astype(np.int16),
        "p_sacrum": p.mean(axis=2).ravel(),
        "p_sacrum_min": p.min(axis=2).ravel(),
        "p_sacrum_max": p.max(axis=2).ravel(),
        "n_frames": np.full(n, k, dtype=np.int16),
        "run_id": [model.run_id] * n,
        "threshold": np.full(n, model.threshold),
        "frames_sha256": [frames_sha256(dataset, subject_id)] * n,
    }
    return pa.Table.from_pydict(columns, schema=SCHEMA)


def default_predictions_path(run_path: Path | str, grids: Path | str) -> Path:
    """RUN/predictions/<dataset folder name>.parquet."""
    return Path(run_path) / PREDICTIONS_DIR / f"{Path(grids).resolve().name}.parquet"


def predict_dataset(
    run_path: Path | str,
    grids: Path | str,
    out: Path | str | None = None,
    *,
    device: str = "auto",
    progress: Callable[[str, int, int], None] | None = None,
) -> Predictions:
    """Score every bin of the dataset at `grids` with the run's stop classifier and write the table
    (default `default_predictions_path`), atomically (a temporary file beside it, then renamed).

    Args:
        progress: called with (subject id, done, total) after each subject.

    Raises:
        CheckpointError: see `load_stop_model`.
        DatasetFormatError: the dataset cannot be read.
    """
    started = time.perf_counter()
    device = resolve_device(device)
    model = load_stop_model(run_path, device)
    dataset = open_dataset(grids)
    path = Path(out) if out is not None else default_predictions_path(run_path, grids)
    parts = []
    for i, sid in enumerate(dataset.subject_ids):
        parts.append(subject_table(model, dataset, sid, device))
        if progress is not None:
            progress(sid, i + 1, len(dataset.subject_ids))
    table = pa.concat_tables(parts) if parts else SCHEMA.empty_table()
    metadata = {
        "format": PREDICTIONS_FORMAT,
        "format_version": PREDICTIONS_FORMAT_VERSION,
        "p_sacrum": "mean over the bin's frames of the stop classifier's P(sacrum) per frame",
        "run": {
            "path": str(model.run.path),
            "id": model.run_id,
            "kind": model.run.kind,
            "threshold": model.threshold,
            "threshold_source": model.threshold_source,
            "image_size": list(model.image_size),
        },
        "dataset": {"root": str(dataset.root), "version": dataset.version},
        "created": dt.datetime.now(dt.UTC).isoformat(),
    }
    table = table.replace_schema_metadata({METADATA_KEY: json.dumps(metadata).encode()})
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(f".{path.name}.partial")
    pq.write_table(table, partial)
    partial.replace(path)
    wall_s = time.perf_counter() - started
    logger.info(
        "predicted %d bins of %s with %s in %.1f s", table.num_rows, dataset.root, model.run_id, wall_s
    )
    return Predictions(path, model.run_id, model.threshold, len(parts), table.num_rows, wall_s)
