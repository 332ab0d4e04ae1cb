"""A synthetic cohort: subjects synthesised in parallel, one process per core."""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import queue
import time
from collections.abc import Callable
from concurrent.futures import Future, ProcessPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from sacrum_data import __version__
from sacrum_data.errors import ConfigError
from sacrum_data.synth.subject import SubjectSummary, SynthOptions, synthesize_subject

CohortProgress = Callable[[str, int, int], None]
"""Called with (subject id, frames done, frames in total) as subjects are rendered."""


@dataclass(frozen=True)
class CohortResult:
    """What `synthesize_cohort` wrote."""

    out_dir: Path
    subjects: tuple[SubjectSummary, ...]
    elapsed_s: float


def subject_ids(n_subjects: int) -> list[str]:
    """Subject folder names: S01, S02, ... (wider when there are 100 or more)."""
    width = max(2, len(str(n_subjects)))
    return [f"S{i + 1:0{width}d}" for i in range(n_subjects)]


def synthesize_cohort(
    out_dir: Path,
    n_subjects: int,
    seed: int,
    options: SynthOptions,
    *,
    jobs: int | None = None,
    force: bool = False,
    on_progress: CohortProgress | None = None,
) -> CohortResult:
    """Write `n_subjects` raw recordings into `out_dir` and their truth into `out_dir/_truth`.

    Raises:
        ConfigError: for a non-positive count, or when a subject folder exists and `force` is off.
    """
    if n_subjects < 1:
        raise ConfigError(f"--subjects must be at least 1, got {n_subjects}.")
    ids = subject_ids(n_subjects)
    existing = [s for s in ids if (out_dir / s).exists() or (out_dir / "_truth" / s).exists()]
    if existing and not force:
        raise ConfigError(f"'{out_dir}' already holds {', '.join(existing)}; pass --force to overwrite them.")
    out_dir.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    jobs = max(1, min(jobs or os.cpu_count() or 1, n_subjects))
    if jobs == 1:
        summaries = [
            synthesize_subject(out_dir, sid, seed, i, options, _bind(on_progress, sid))
            for i, sid in enumerate(ids)
        ]
    else:
        summaries = _synthesize_parallel(out_dir, ids, seed, options, jobs, on_progress)
    _write_cohort_record(out_dir, seed, options, summaries)
    return CohortResult(out_dir, tuple(summaries), time.perf_counter() - started)


def _bind(on_progress: CohortProgress | None, sid: str) -> Callable[[int, int], None] | None:
    if on_progress is None:
        return None
    return lambda done, total: on_progress(sid, done, total)


def _synthesize_parallel(
    out_dir: Path,
    ids: list[str],
    seed: int,
    options: SynthOptions,
    jobs: int,
    on_progress: CohortProgress | None,
) -> list[SubjectSummary]:
    """Subjects in worker processes; their progress comes back through a managed queue."""
    context = mp.get_context("spawn")
    with (
        context.Manager() as manager,
        ProcessPoolExecutor(max_workers=jobs, mp_context=context, initializer=_init_worker) as pool,
    ):
        updates: Any = manager.Queue()
        futures: list[Future[SubjectSummary]] = [
            pool.submit(_synthesize_reporting, out_dir, sid, seed, i, options, updates)
            for i, sid in enumerate(ids)
        ]
        while not all(f.done() for f in futures):
            _drain(updates, on_progress, timeout_s=0.2)
        _drain(updates, on_progress, timeout_s=0.0)
        return [f.result() for f in futures]


def _drain(updates: Any, on_progress: CohortProgress | None, timeout_s: float) -> None:
    try:
        item = updates.get(timeout=timeout_s) if timeout_s > 0 else updates.get_nowait()
        while True:
            if on_progress is not None:
                on_progress(*item)
            item = updates.get_nowait()
    except queue.Empty:
        return


def _init_worker() -> None:
    """One thread per worker process: the processes already use every core."""
    import cv2

    cv2.setNumThreads(1)


def _synthesize_reporting(
    out_dir: Path, sid: str, seed: int, index: int, options: SynthOptions, updates: Any
) -> SubjectSummary:
    return synthesize_subject(out_dir, sid, seed, index, options, lambda d, t: updates.put((sid, d, t)))


def _write_cohort_record(
    out_dir: Path, seed: int, options: SynthOptions, summaries: list[SubjectSummary]
) -> None:
    record = {
        "tool": "sacrum-data synth",
        "tool_version": __version__,
        "seed": seed,
        "preset": asdict(options.preset),
        "container": options.container.value,
        "codec": options.codec.value,
        "subjects": [asdict(s) for s in summaries],
    }
    truth = out_dir / "_truth"
    truth.mkdir(exist_ok=True)
    (truth / "cohort.json").write_text(json.dumps(record, indent=2, default=str) + "\n")
