"""The hidden ground truth of a synthetic subject, written beside the recordings for tests and scoring.

Ingest never reads it. Grid convention (the same as ingest's default): row = sweep in acquisition order,
column 0 = the end where the first sweep starts (caudal), 15 equal segments per sweep.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt
import pandas as pd

from sacrum_data.synth.frame_truth import FrameTruth
from sacrum_data.synth.render import Renderer
from sacrum_data.synth.robot import patient_xy_mm, probe_poses_in_base
from sacrum_data.synth.trajectory import PhaseKind

if TYPE_CHECKING:
    from sacrum_data.synth.scene import SubjectSession

N_COLS = 15
GOAL_FRACTION = 0.25
"""A bin is a goal when on average >= 25 % of the aperture shows the sacrum (~10 mm of 39 mm)."""
GOAL_SAMPLES = 9
GOAL_SPAN = 0.6
"""Goal fractions are averaged over the central 60 % of a segment, where ingest picks its frames."""


@dataclass(frozen=True)
class SubjectTruth:
    """Everything drawn and rendered for one subject."""

    subject_id: str
    seed: int
    index: int
    preset: str
    session: SubjectSession
    """What was drawn before rendering (`scene.draw_session`)."""
    frame_truth: list[FrameTruth]


def write_truth(folder: Path, truth: SubjectTruth, renderer: Renderer) -> int:
    """Write subject.json, frames.parquet and bins.parquet into `folder`; return the number of goal bins."""
    bins = _bin_truth(truth, renderer)
    _frame_table(truth).to_parquet(folder / "frames.parquet", index=False)
    bins.to_parquet(folder / "bins.parquet", index=False)
    goals = bins.loc[bins["is_goal"], ["row", "col"]].to_numpy().tolist()
    (folder / "subject.json").write_text(json.dumps(_subject_record(truth, goals), indent=2) + "\n")
    return len(goals)


@dataclass(frozen=True)
class _SweepArc:
    """Arc length along one sweep's true probe path (base frame) as a function of scan-frame y."""

    y_mm: npt.NDArray[np.float64]
    """Scan-frame y, increasing from the caudal end (M,)."""
    arc_mm: npt.NDArray[np.float64]
    """Arc length of the path from the caudal end at those y (M,)."""


def _sweep_arcs(truth: SubjectTruth) -> list[_SweepArc]:
    """Segments are equal in length along each sweep's own path (as ingest cuts them), not in y."""
    arcs = []
    for phase in (p for p in truth.session.trajectory.phases if p.kind == PhaseKind.SWEEP):
        t = np.linspace(phase.t_start_s, phase.t_start_s + phase.duration_s, 2001)
        samples = truth.session.trajectory.sample(t)
        position, _ = probe_poses_in_base(
            t, samples, truth.session.setup, truth.session.anatomy.skin_height_mm
        )
        order = np.argsort(samples.y_mm, kind="stable")
        y, path = samples.y_mm[order], position[order]
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
        arcs.append(_SweepArc(y, arc))
    return arcs


def sweep_columns(
    arcs: list[_SweepArc], sweep: npt.NDArray[np.int64], y_mm: npt.NDArray[np.float64]
) -> npt.NDArray[np.int64]:
    """Grid column of scan-frame positions `y_mm` on sweeps `sweep` (N,); -1 off the sweeps."""
    col = np.full(len(sweep), -1, dtype=np.int64)
    for row, arc in enumerate(arcs):
        on = sweep == row
        s = np.interp(y_mm[on], arc.y_mm, arc.arc_mm)
        col[on] = np.clip(np.floor(N_COLS * s / arc.arc_mm[-1]), 0, N_COLS - 1).astype(np.int64)
    return col


def _frame_table(truth: SubjectTruth) -> pd.DataFrame:
    """One row per video frame: times, true pose of the shown image, sweep, bin and what it shows."""
    frames = truth.session.frames
    samples = truth.session.trajectory.sample(frames.acquisition_s)
    position_mm, quat = probe_poses_in_base(
        frames.acquisition_s, samples, truth.session.setup, truth.session.anatomy.skin_height_mm
    )
    px, py = patient_xy_mm(samples, truth.session.setup)
    col = sweep_columns(_sweep_arcs(truth), samples.sweep, samples.y_mm)
    fractions = np.array([t[:5] for t in truth.frame_truth], dtype=np.float64).reshape(-1, 5)
    table = {
        "frame_index": np.arange(len(frames.capture_s)),
        "capture_ns": truth.session.epoch_ns + np.round(frames.capture_s * 1e9).astype(np.int64),
        "acquisition_ns": truth.session.epoch_ns + np.round(frames.acquisition_s * 1e9).astype(np.int64),
        "scan_index": frames.scan_index,
        "is_duplicate": frames.is_duplicate,
        "dropped_before": frames.dropped_before,
        "x_mm": position_mm[:, 0],
        "y_mm": position_mm[:, 1],
        "z_mm": position_mm[:, 2],
        "qx": quat[:, 0],
        "qy": quat[:, 1],
        "qz": quat[:, 2],
        "qw": quat[:, 3],
        "patient_x_mm": px,
        "patient_y_mm": py,
        "sweep": samples.sweep,
        "col": col,
        "in_sweep_motion": samples.in_sweep_motion,
        "phase": [truth.session.trajectory.phases[int(p)].kind.value for p in samples.phase],
        "contact": samples.contact,
    }
    for j, name in enumerate(("f_sacrum", "f_lumbar", "f_ilium", "f_bone", "f_contact")):
        table[name] = fractions[:, j]
    table["level"] = [t.level for t in truth.frame_truth]
    return pd.DataFrame(table)


def _bin_truth(truth: SubjectTruth, renderer: Renderer) -> pd.DataFrame:
    """Per (row, col): the segment centre and the mean fractions over its central part; goal or not."""
    plan = truth.session.trajectory.plan
    shifts = np.asarray(truth.session.setup.patient_shift_mm)
    rows: list[dict[str, Any]] = []
    offsets = np.linspace(-0.5, 0.5, GOAL_SAMPLES) * GOAL_SPAN + 0.5
    for row, arc in enumerate(_sweep_arcs(truth)):
        length = arc.arc_mm[-1]
        for col in range(N_COLS):
            ys = np.interp((col + offsets) * length / N_COLS, arc.arc_mm, arc.y_mm)
            x = float(plan.x_mm[row])
            found = [renderer.truth_at(x - shifts[row, 0], float(y) - shifts[row, 1], 0.0) for y in ys]
            f = np.array([t[:3] for t in found], dtype=np.float64).mean(axis=0)
            rows.append(
                {
                    "row": row,
                    "col": col,
                    "scan_x_mm": x,
                    "scan_y_mm": float(np.interp((col + 0.5) * length / N_COLS, arc.arc_mm, arc.y_mm)),
                    "f_sacrum": f[0],
                    "f_lumbar": f[1],
                    "f_ilium": f[2],
                    "is_goal": bool(f[0] >= GOAL_FRACTION),
                }
            )
    return pd.DataFrame(rows)


def _subject_record(truth: SubjectTruth, goals: list[list[int]]) -> dict[str, Any]:
    plan = truth.session.trajectory.plan
    clock = truth.session.clock
    return {
        "subject_id": truth.subject_id,
        "seed": truth.seed,
        "index": truth.index,
        "preset": truth.preset,
        "grid": {
            "rows": plan.n_sweeps,
            "cols": N_COLS,
            "convention": "row = sweep in acquisition order; col 0 = the end where the first sweep starts",
        },
        "goal_bins": goals,
        "clock": {
            "robot_log_start_ns": truth.session.epoch_ns,
            "video_start_ns": truth.session.epoch_ns + round(clock.video_start_s * 1e9),
            "offset_s": clock.video_start_s,
            "drift_ppm": clock.drift_ppm,
            "latency_s": clock.latency_s,
            "fps": clock.fps,
            "scanner_rate_hz": clock.scanner_rate_hz,
            "has_timestamps": truth.session.has_timestamps,
            "n_dropped": int(truth.session.frames.dropped_before.sum()),
            "n_duplicates": int(truth.session.frames.is_duplicate.sum()),
        },
        "sweeps": {
            "x_mm": plan.x_mm.tolist(),
            "y_start_mm": plan.y_start_mm.tolist(),
            "y_end_mm": plan.y_end_mm.tolist(),
            "speed_mm_s": plan.speed_mm_s.tolist(),
        },
        "robot": asdict(truth.session.setup),
        "anatomy": asdict(truth.session.anatomy.params),
        "imaging": asdict(truth.session.imaging),
    }
