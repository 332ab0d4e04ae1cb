"""What `sacrum-train navigate` does: a trained run's agent drives the simulated probe over subjects of a
synthetic cohort at each positioning-noise level, scored beside its grid figures, into a folder.

The folder gets navigation.json (settings, figures per noise level, the grid figures of the same subjects
when the run's dataset holds them), runs.csv (every run, `navigate.EXTRA_COLUMNS` included),
per_subject.csv, noise.json and noise.md (how success falls with the noise) and trajectories.png.
"""

from __future__ import annotations

import dataclasses
import json
import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from sacrum_train.config import AgentKind, resolve_device
from sacrum_train.data import load_grid_data, make_grid_data
from sacrum_train.errors import TrainConfigError, TrainDataError
from sacrum_train.evaluate import evaluate_policy
from sacrum_train.metrics import METRIC_DEFINITIONS, json_value, metrics_from_records
from sacrum_train.navigate import NavigateSettings, agent_policy, navigate_subject, oracle_policy
from sacrum_train.probe import ProbeConfig, ProbeSubject
from sacrum_train.runs import RunFolder
from sacrum_train.workflow import Agent, load_agent

logger = logging.getLogger(__name__)

ORACLE = "oracle"
DEFAULT_SUBJECTS = 4
"""Subjects navigated when neither subjects nor a split are named and the run's test split is not in
the cohort: S01 .. S04."""
OFF_GRID_DEFINITIONS = {
    "reachability": "off the grid: share of runs that stopped with the probe over the sacrum "
    "(truth_at(x, y, 0).f_sacrum >= 0.25 at the stop pose)",
    "correct move": "a move after which the fewest moves to a pose over the sacrum (on the lattice of poses "
    "the probe's moves reach) is strictly smaller than before; a border bump is not correct",
    "noise_mm": "SD of each reached position's error, per axis in the skin plane (mm)",
    "noise_deg": "SD of the probe's yaw error at each reached pose (degrees)",
}
SUMMARY_KEYS = (
    "reachability_mean",
    "reachability_median",
    "correctness_mean",
    "correctness_median",
    "move_correctness_mean",
    "runs",
)


@dataclass(frozen=True)
class NavigateRequest:
    """One `sacrum-train navigate` call."""

    run: Path
    """The trained run folder (classifier-policy CNN, V-, M- or MS-DQN)."""
    preset: str
    """The synthetic cohort's preset (`sacrum-data synth --preset`)."""
    synth_seed: int
    """The synthetic cohort's seed (`sacrum-data synth --seed`)."""
    out: Path
    """The folder to write."""
    subjects: tuple[int, ...] | None = None
    """Cohort indices (0 = S01) to navigate; None: the split's, else see `DEFAULT_SUBJECTS`."""
    split: str | None = None
    """Navigate the subjects of this split of the run's dataset (which must be the cohort)."""
    noise_mm: tuple[float, ...] = (0.0, 1.0, 2.0, 5.0)
    """Positioning-noise levels (translation SD, mm)."""
    deg_per_mm: float = 1.0
    """Rotation SD of a level, in degrees per mm of its translation SD."""
    drift_mm: float = 0.0
    """Patient motion per action (mm)."""
    settings: NavigateSettings = field(default_factory=NavigateSettings)
    oracle: bool = True
    """Also drive the oracle (the truth's policy) at every level."""
    device: str = "cpu"
    trajectories: int = 8
    """Runs drawn per panel of trajectories.png."""


Progress = Callable[[str], None]


def _placeholder_agent(run: RunFolder, device: str) -> Agent:
    """The run's agent; `load_agent` reads only the image size and the device of the data it is given."""
    height, width = _image_size(run)
    frames = np.zeros((1, 1, 1, 1, height, width), dtype=np.uint8)
    data = make_grid_data(frames, np.ones((1, 1, 1), dtype=bool), ["probe"], {}).to(device)
    return load_agent(run, data)


def _image_size(run: RunFolder) -> tuple[int, int]:
    size = run.info.get("dataset", {}).get("image_size") or run.info["config"]["image_size"]
    return int(size[0]), int(size[1])


def cohort_subjects(run: RunFolder, preset: str, seed: int) -> tuple[dict[int, str], str]:
    """Which subjects of the run's dataset are subjects of the cohort (preset, seed), by the hidden truth
    that `sacrum-data synth` wrote beside the raw recordings the dataset was ingested from (the raw folder
    is the one the dataset's history says the last ingest of the subject read).

    Returns:
        cohort index -> dataset subject id, and a note when none are (why).
    """
    from sacrum_data import open_dataset
    from sacrum_data.errors import SacrumDataError

    root = run.info.get("dataset", {}).get("root") or ""
    try:
        dataset = open_dataset(root, verify=False)
    except (SacrumDataError, OSError) as exc:
        return {}, f"the run's dataset '{root}' cannot be read ({exc})"
    found: dict[int, str] = {}
    history = [h for h in reversed(dataset.manifest.get("history", [])) if isinstance(h, dict)]
    for sid in dataset.subject_ids:
        # The last ingest that wrote the subject names the raw folder it read.
        raws = (h.get("parameters", {}).get("raw") for h in history if sid in h.get("subjects", ()))
        raw = next((r for r in raws if r), None)
        if not raw:
            continue
        for base in (Path(raw), Path.cwd() / raw, dataset.root.parent / raw):
            file = base / "_truth" / sid / "subject.json"
            if file.is_file():
                try:
                    record = json.loads(file.read_text(encoding="utf-8"))
                    if record.get("seed") == seed and record.get("preset") == preset:
                        found[int(record["index"])] = sid
                except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
                    logger.warning("cannot read %s (%s); %s is left out of the grid figures", file, exc, sid)
                break
    note = (
        ""
        if found
        else f"no subject of '{root}' comes from `sacrum-data synth --preset {preset} --seed {seed}`"
    )
    return found, note


def _chosen(request: NavigateRequest, run: RunFolder, cohort: dict[int, str], note: str) -> tuple[int, ...]:
    """The cohort indices to navigate."""
    if request.subjects is not None:
        if not request.subjects or min(request.subjects) < 0:
            raise TrainConfigError(f"Subjects must be cohort indices >= 0 (0 = S01), not {request.subjects}.")
        return tuple(request.subjects)
    index = {sid: i for i, sid in cohort.items()}
    split = request.split or "test"
    named = run.info.get("dataset", {}).get("splits", {}).get(split, [])
    chosen = tuple(sorted(index[s] for s in named if s in index))
    if request.split is not None and not chosen:
        raise TrainDataError(
            f"The '{split}' subjects of the run '{run.path}' are not in the cohort: {note or 'none match'}. "
            "Name cohort subjects with --subjects."
        )
    return chosen or tuple(range(DEFAULT_SUBJECTS))


def navigate_run(request: NavigateRequest, progress: Progress | None = None) -> dict[str, Any]:
    """Drive the run's agent (and the oracle) off the grid at every noise level; write `request.out`.

    Returns:
        What navigation.json holds.

    Raises:
        CheckpointError: the run folder or its agent cannot be read.
        TrainConfigError, TrainDataError: bad settings or subjects.
    """
    say = progress or (lambda _: None)
    run = RunFolder.open(request.run)
    kind = AgentKind(run.kind)
    if kind is AgentKind.CLASSIFIER:
        raise TrainConfigError(
            f"'{run.path}' is a stop classifier run: it cannot move. "
            "Navigate a cnn, v-dqn, m-dqn or ms-dqn run."
        )
    device = resolve_device(request.device)
    agent = _placeholder_agent(run, device)
    cohort, note = cohort_subjects(run, request.preset, request.synth_seed)
    indices = _chosen(request, run, cohort, note)
    subjects = []
    for n, i in enumerate(indices, start=1):
        subject_id = cohort.get(i, f"S{i + 1:02d}")
        say(f"subject {n}/{len(indices)}: drawing {subject_id} and its sacrum map")
        subject = ProbeSubject.draw(request.preset, request.synth_seed, i)
        subject.subject_id = cohort.get(i, subject.subject_id)
        subjects.append(subject)
    policies = [(kind.value, agent_policy(agent.policy, agent.spec, device))]
    if request.oracle:
        policies.append((ORACLE, oracle_policy()))
    tables = []
    for level in request.noise_mm:
        config = ProbeConfig(level, level * request.deg_per_mm, request.drift_mm, image_size=_image_size(run))
        for name, policy in policies:
            for subject in subjects:
                say(f"noise {level:g} mm, {name}, {subject.subject_id}")
                tables.append(navigate_subject(policy, subject, config, request.settings).assign(policy=name))
    records = pd.concat(tables, ignore_index=True)
    grid, grid_note = _grid_figures(request, run, agent, cohort, indices, note, device)
    return _write(request, run, records, grid, grid_note, subjects)


def _grid_figures(
    request: NavigateRequest,
    run: RunFolder,
    agent: Agent,
    cohort: dict[int, str],
    indices: Sequence[int],
    note: str,
    device: str,
) -> tuple[dict[str, Any] | None, str]:
    """The grid protocol's figures of the same subjects, when the run's dataset holds all of them."""
    missing = [f"S{i + 1:02d}" for i in indices if i not in cohort]
    if missing:
        return None, note or f"the run's dataset does not hold {', '.join(missing)} of this cohort"
    data = load_grid_data(run.info["dataset"]["root"], _image_size(run)).to(device)
    picked = tuple(data.subject_ids.index(cohort[i]) for i in indices)
    data = dataclasses.replace(data, splits={**data.splits, "navigate": picked})
    on_grid = load_agent(run, data)
    evaluation = evaluate_policy(
        on_grid.policy,
        data,
        "navigate",
        spec=on_grid.spec,
        max_actions=request.settings.max_actions,
        seed=request.settings.seed,
    )
    per_subject = evaluation.per_subject[["subject", "reachability", "correctness"]]
    return {
        "summary": {k: json_value(evaluation.summary[k]) for k in SUMMARY_KEYS},
        "per_subject": [{k: json_value(v) for k, v in r.items()} for r in per_subject.to_dict("records")],
    }, ""


def noise_table(records: pd.DataFrame) -> pd.DataFrame:
    """One row per (policy, noise level): the paper's figures off the grid (`metrics_from_records`)."""
    rows = []
    for (name, level), part in records.groupby(["policy", "noise_mm"], sort=False):
        _, summary = metrics_from_records(part)
        rows.append(
            {
                "policy": name,
                "noise_mm": level,
                "noise_deg": float(part["noise_deg"].iloc[0]),
                "drift_mm": float(part["drift_mm"].iloc[0]),
                **{k: summary[k] for k in SUMMARY_KEYS},
                "subjects": summary["subjects"],
            }
        )
    return pd.DataFrame(rows)


def _markdown(table: pd.DataFrame) -> str:
    header = "| " + " | ".join(table.columns) + " |"
    lines = [header, "|" + "---|" * len(table.columns)]
    settings = {"noise_mm", "noise_deg", "drift_mm"}
    for row in table.itertuples(index=False):
        cells = [
            f"{v:g}" if name in settings else f"{v:.3f}" if isinstance(v, float) else str(v)
            for name, v in zip(table.columns, row, strict=True)
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _write(
    request: NavigateRequest,
    run: RunFolder,
    records: pd.DataFrame,
    grid: dict[str, Any] | None,
    grid_note: str,
    subjects: Sequence[ProbeSubject],
) -> dict[str, Any]:
    from sacrum_train.navigate_plots import plot_trajectories

    out = request.out
    out.mkdir(parents=True, exist_ok=True)
    records.to_csv(out / "runs.csv", index=False)
    per_subject = []
    for (name, level), part in records.groupby(["policy", "noise_mm"], sort=False):
        table, _ = metrics_from_records(part)
        per_subject.append(table.assign(policy=str(name), noise_mm=float(level)))  # type: ignore[arg-type]
    pd.concat(per_subject, ignore_index=True).to_csv(out / "per_subject.csv", index=False)
    table = noise_table(records)
    rows = [{k: json_value(v) for k, v in r.items()} for r in table.to_dict("records")]
    (out / "noise.json").write_text(json.dumps(rows, indent=2) + "\n", encoding="utf-8")
    (out / "noise.md").write_text(_markdown(table), encoding="utf-8")
    kind = run.kind
    plot_trajectories(
        out / "trajectories.png", subjects[0], records[records["policy"] == kind], request.trajectories
    )
    document = {
        "run": str(run.path),
        "kind": kind,
        "preset": request.preset,
        "synth_seed": request.synth_seed,
        "subjects": [s.subject_id for s in subjects],
        "subject_indices": [s.index for s in subjects],
        "settings": dataclasses.asdict(request.settings),
        "deg_per_mm": request.deg_per_mm,
        "drift_mm": request.drift_mm,
        "noise": rows,
        "grid": grid,
        "grid_note": grid_note,
        "definitions": {**METRIC_DEFINITIONS, **OFF_GRID_DEFINITIONS},
    }
    (out / "navigation.json").write_text(json.dumps(document, indent=2, default=str) + "\n", encoding="utf-8")
    return document
