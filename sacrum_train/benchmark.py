"""Table I with seeds, and hyperparameter sweeps: every (agent, seed) a run folder, trained as a task on Ray.

```
DIR/classifier-seed0/ ...   one run folder per (agent, seed) (a sweep: per value too, ms-dqn-lr1e-4-seed0)
DIR/ms-dqn-seed0/           MS-DQN with the stop classifier of its seed (a task that waits for it)
DIR/table.md, table.json    the table: mean ± sd over seeds (beside the paper's), one row per run
DIR/table.png               the bars with their spread
```

Decisions:
    * Ray runs the tasks; the driver starts them in plan order, one per free CPU, each once the run it
      needs has ended (`task_order.run_in_order`: seed 0's runs end first). Each run is one task asking
      for one CPU (and, on CUDA, `gpus_per_task` of a GPU), with torch on one thread: the tasks already
      use every core.
      `ray.init` starts a local Ray on the machine's cores unless an address joins a running cluster
      (whose machines must have this package and see the dataset at the same path).
    * A run is finished when its eval/test/evaluation.json is there (it is written last): a rerun skips
      it. A DQN run with checkpoints/last.pt resumes from it (`train_dqn_agent(resume=True)`); any other
      unfinished run starts over. A finished or resumable run made with another config is refused
      (the MS-DQN stop threshold, which training tunes, aside): pass force or another folder.
    * A failed run does not stop the others; after all have ended the first failure is raised.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import os
import re
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

from sacrum_train.config import (
    AgentKind,
    DQNConfig,
    NetConfig,
    SupervisedConfig,
    build_config,
    variant_defaults,
)
from sacrum_train.errors import TrainConfigError
from sacrum_train.runs import RUN_FILE
from sacrum_train.table import (
    NAMES,
    PAPER_TABLE,
    SeedResult,
    format_table,
    render_markdown,
    run_figures,
    summarise,
    table_document,
)
from sacrum_train.task_order import run_in_order
from sacrum_train.workflow import train_classifier, train_dqn_agent

__all__ = [
    "PAPER_TABLE",
    "Cluster",
    "RunPlan",
    "TableResult",
    "format_table",
    "plan_benchmark",
    "plan_sweep",
    "run_benchmark",
    "run_one",
    "run_plans",
    "run_sweep",
]

logger = logging.getLogger(__name__)

TABLE_AGENTS = (AgentKind.CNN, AgentKind.V_DQN, AgentKind.M_DQN, AgentKind.MS_DQN)
_TUNED = {"stop_threshold"}  # config keys a finished run may differ in: training sets them
C = TypeVar("C", bound=NetConfig)


@dataclass(frozen=True)
class RunPlan:
    """One run of a table: what it trains, with which config, into which folder."""

    name: str
    """Its folder under the table's folder, e.g. ms-dqn-seed1."""
    kind: AgentKind
    config: DQNConfig | SupervisedConfig
    group: str
    """The table row: the model's name, or the swept value."""
    classifier: str | None = None
    """MS-DQN: the name of the stop classifier run it uses."""


@dataclass(frozen=True)
class Cluster:
    """Where the tasks run."""

    cpus: int | None = None
    """CPUs of a local Ray (None: every core of this machine)."""
    address: str | None = None
    """A running Ray cluster to join instead (ray.init(address=...))."""
    gpus_per_task: float | None = None
    """GPU share of each run (None: 1 when the runs use CUDA, else 0)."""


@dataclass(frozen=True)
class TableResult:
    """What a benchmark or sweep wrote: the Markdown table and every run's result."""

    markdown: str
    results: list[SeedResult]


def _seed_config(config: C, seed: int) -> C:
    """A run's config: its seed, torch on one thread (the tasks share the cores)."""
    return dataclasses.replace(config, seed=seed, threads=1)


def _classifier_config(supervised: SupervisedConfig, net: NetConfig, seed: int) -> SupervisedConfig:
    """The stop classifier of an MS-DQN run: its frames, backbone and device, the supervised budget."""
    shared = dataclasses.replace(
        supervised, image_size=net.image_size, backbone=net.backbone, device=net.device
    )
    return dataclasses.replace(shared, seed=seed, threads=1)


def plan_benchmark(dqn: DQNConfig, supervised: SupervisedConfig, seeds: Sequence[int]) -> list[RunPlan]:
    """Table I's runs: per seed the stop classifier, the CNN baseline, V-, M- and MS-DQN.

    `dqn` is the shared budget (steps, image size, ...); each variant takes its own memory and actions.
    """
    plans = []
    for seed in seeds:
        classifier = f"classifier-seed{seed}"
        plans.append(
            RunPlan(classifier, AgentKind.CLASSIFIER, _classifier_config(supervised, dqn, seed), "stop")
        )
        plans.append(
            RunPlan(f"cnn-seed{seed}", AgentKind.CNN, _seed_config(supervised, seed), NAMES[AgentKind.CNN])
        )
        for kind in TABLE_AGENTS[1:]:
            config = _variant(kind, dqn)
            uses = classifier if kind is AgentKind.MS_DQN else None
            plans.append(
                RunPlan(f"{kind.value}-seed{seed}", kind, _seed_config(config, seed), NAMES[kind], uses)
            )
    return plans


def plan_sweep(
    kind: AgentKind,
    param: str,
    values: Sequence[str],
    seeds: Sequence[int],
    *,
    dqn: DQNConfig,
    supervised: SupervisedConfig,
) -> list[RunPlan]:
    """One agent over the values of one hyperparameter x seeds (MS-DQN: with a stop classifier per seed,
    per value too when the value changes the frames or the network).

    Raises:
        TrainConfigError: the agent has no such hyperparameter, or a value does not fit it.
    """
    is_dqn = kind not in (AgentKind.CLASSIFIER, AgentKind.CNN)
    base: DQNConfig | SupervisedConfig = _variant(kind, dqn) if is_dqn else supervised
    shared = param in {f.name for f in dataclasses.fields(NetConfig)}
    plans: list[RunPlan] = []
    for value in values:
        given: Any = {"true": True, "false": False}.get(value.lower(), value)
        config = build_config(type(base), base, None, {param: given})
        label = re.sub(r"[^A-Za-z0-9.+-]", "_", f"{param}{value}")
        for seed in seeds:
            classifier = None
            if kind is AgentKind.MS_DQN:
                classifier = f"classifier-{label}-seed{seed}" if shared else f"classifier-seed{seed}"
                if all(p.name != classifier for p in plans):
                    stop = _classifier_config(supervised, config, seed)
                    plans.append(RunPlan(classifier, AgentKind.CLASSIFIER, stop, "stop"))
            group = f"{param} = {value}"
            plans.append(
                RunPlan(
                    f"{kind.value}-{label}-seed{seed}", kind, _seed_config(config, seed), group, classifier
                )
            )
    return plans


def _variant(kind: AgentKind, dqn: DQNConfig) -> DQNConfig:
    """The shared DQN budget with a variant's memory and actions."""
    variant = variant_defaults(kind)
    return dataclasses.replace(
        dqn,
        frame_history=variant.frame_history,
        action_memory=variant.action_memory,
        n_actions=variant.n_actions,
    )


def _finished(folder: Path) -> dict[str, Any] | None:
    """The run's test evaluation when it is complete, else None."""
    try:
        document = json.loads((folder / "eval" / "test" / "evaluation.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return document if isinstance(document, dict) and "kind" in document else None


def _check_same_config(folder: Path, plan: RunPlan) -> None:
    stored = json.loads((folder / RUN_FILE).read_text(encoding="utf-8"))
    wanted = json.loads(json.dumps(dataclasses.asdict(plan.config), default=str))
    differ = sorted(
        key
        for key in wanted.keys() | stored["config"].keys()
        if key not in _TUNED and wanted.get(key) != stored["config"].get(key)
    )
    if stored.get("kind") != plan.kind.value or differ:
        raise TrainConfigError(
            f"'{folder}' holds a {stored.get('kind')} run made with other settings ({', '.join(differ)}); "
            "pass --force to train it again, or choose another --out."
        )


def run_one(grids: Path, out: Path, plan: RunPlan, *, force: bool = False) -> SeedResult:
    """Train one planned run into out/<name> (skipped when finished; a DQN resumed from last.pt), and
    return its test figures."""
    folder = out / plan.name
    started = time.perf_counter()
    seed = plan.config.seed
    if not force and (document := _finished(folder)) is not None:
        _check_same_config(folder, plan)
        return SeedResult(plan.name, plan.kind, seed, plan.group, "skipped", 0.0, run_figures(document))
    if isinstance(plan.config, SupervisedConfig):
        stop = plan.kind is AgentKind.CLASSIFIER
        trained = train_classifier(grids, folder, plan.config, stop=stop, force=True)
        status = "trained"
    else:
        resume = not force and (folder / "checkpoints" / "last.pt").is_file()
        if resume:
            _check_same_config(folder, plan)
        classifier = out / plan.classifier if plan.classifier else None
        trained = train_dqn_agent(
            plan.kind, grids, folder, plan.config, stop_classifier=classifier, resume=resume, force=True
        )
        status = "resumed" if resume else "trained"
    wall = time.perf_counter() - started
    return SeedResult(plan.name, plan.kind, seed, plan.group, status, wall, run_figures(trained.test))


def _run_task(grids: Path, out: Path, plan: RunPlan, force: bool) -> SeedResult:
    """The body of a Ray task (started once the run it needs has ended: `run_in_order`)."""
    return run_one(grids, out, plan, force=force)


def _gpus_per_task(cluster: Cluster, plans: Sequence[RunPlan]) -> float:
    if cluster.gpus_per_task is not None:
        return cluster.gpus_per_task
    import torch

    wants_cuda = any(p.config.device != "cpu" for p in plans)
    return 1.0 if wants_cuda and torch.cuda.is_available() else 0.0


def run_plans(
    grids: Path,
    out: Path,
    plans: Sequence[RunPlan],
    *,
    cluster: Cluster = Cluster(),
    force: bool = False,
    on_done: Callable[[SeedResult, int, int], None] | None = None,
) -> list[SeedResult]:
    """Run every plan as a Ray task (a run after the runs it needs), in plan order of the results.

    Uses the Ray this process is connected to, else starts (and afterwards stops) one per `cluster`.

    Raises:
        SacrumDataError: the first run that failed for bad input (after every other run has ended).
    """
    import ray

    grids, out = grids.resolve(), out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    started_here = not ray.is_initialized()
    if started_here:
        if cluster.address is not None:
            ray.init(address=cluster.address)
        else:
            ray.init(address="local", num_cpus=cluster.cpus or os.cpu_count(), include_dashboard=False)
    try:
        gpus = _gpus_per_task(cluster, plans)
        task = ray.remote(_run_task).options(num_cpus=1, num_gpus=gpus)
        resources = ray.cluster_resources()
        slots = max(1, int(resources.get("CPU", 1)))
        if gpus > 0:
            slots = min(slots, max(1, int(resources.get("GPU", 0) / gpus)))
        return run_in_order(task, (grids, out, force), plans, slots, on_done)
    finally:
        if started_here:
            ray.shutdown()


def _write_table(out: Path, results: list[SeedResult], markdown: str, **settings: Any) -> None:
    from sacrum_train import plots

    rows = summarise(results)
    (out / "table.md").write_text(markdown + "\n", encoding="utf-8")
    document = table_document(rows, results, **settings)
    (out / "table.json").write_text(json.dumps(document, indent=2) + "\n", encoding="utf-8")
    paper = settings.get("kind") == "benchmark"
    plots.plot_table_bars(out / "table.png", rows, paper=PAPER_TABLE if paper else None)


def run_benchmark(
    grids: Path,
    out: Path,
    *,
    dqn: DQNConfig,
    supervised: SupervisedConfig,
    seeds: Sequence[int],
    cluster: Cluster = Cluster(),
    force: bool = False,
    on_done: Callable[[SeedResult, int, int], None] | None = None,
) -> TableResult:
    """Table I: the four agents (MS-DQN with its stop classifier) for every seed, as Ray tasks; writes
    table.md, table.json and table.png in `out`."""
    results = run_plans(
        grids, out, plan_benchmark(dqn, supervised, seeds), cluster=cluster, force=force, on_done=on_done
    )
    seen = ", ".join(map(str, seeds))
    title = (
        f"Table I: test subjects x every start bin, at most {dqn.eval_actions} actions; "
        f"mean ± sd over seeds {seen}"
    )
    markdown = render_markdown(summarise(results), results, title=title)
    _write_table(out, results, markdown, kind="benchmark", grids=str(grids), seeds=list(seeds))
    return TableResult(markdown, results)


def run_sweep(
    grids: Path,
    out: Path,
    kind: AgentKind,
    param: str,
    values: Sequence[str],
    *,
    dqn: DQNConfig,
    supervised: SupervisedConfig,
    seeds: Sequence[int],
    cluster: Cluster = Cluster(),
    force: bool = False,
    on_done: Callable[[SeedResult, int, int], None] | None = None,
) -> TableResult:
    """One agent over the values of a hyperparameter x seeds, as Ray tasks; writes the table as a
    benchmark does (the rows are the values)."""
    plans = plan_sweep(kind, param, values, seeds, dqn=dqn, supervised=supervised)
    results = run_plans(grids, out, plans, cluster=cluster, force=force, on_done=on_done)
    title = f"{NAMES[kind]} over {param}: mean ± sd over seeds {', '.join(map(str, seeds))}"
    markdown = render_markdown(summarise(results), results, title=title, group_heading=param, paper=False)
    _write_table(
        out,
        results,
        markdown,
        kind="sweep",
        agent=kind.value,
        param=param,
        values=list(values),
        grids=str(grids),
        seeds=list(seeds),
    )
    return TableResult(markdown, results)
