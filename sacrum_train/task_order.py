"""Ray tasks started in plan order: at most one per free slot, each once the run it needs has ended.

Ray's own queue starts a task when its arguments are ready, so an MS-DQN waiting for its stop
classifier would start after every later seed's runs, and a benchmark cut short would hold no seed
complete. Here the driver holds the tasks back and starts them in the order of the plans.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from sacrum_data.errors import SacrumDataError

if TYPE_CHECKING:
    from sacrum_train.benchmark import RunPlan
    from sacrum_train.table import SeedResult

logger = logging.getLogger(__name__)


def run_in_order(
    task: Any,
    args: tuple[Path, Path, bool],
    plans: Sequence[RunPlan],
    slots: int,
    on_done: Callable[[SeedResult, int, int], None] | None,
) -> list[SeedResult]:
    """At most `slots` tasks at once, each started in plan order once the run it needs has ended (Ray's
    own queue would start a waiting MS-DQN after every later seed's runs); report each as it ends; raise
    the first failure at the end."""
    import ray
    from ray.exceptions import RayTaskError

    grids, out, force = args  # what every task takes before its plan
    names = {plan.name for plan in plans}
    waiting = list(plans)
    running: dict[Any, str] = {}  # Ray object ref -> run name
    results: dict[str, SeedResult] = {}
    failures: list[tuple[str, Any]] = []
    while waiting or running:
        for plan in list(waiting):
            need = plan.classifier if plan.classifier in names else None
            if len(running) >= slots or (need is not None and need not in results):
                if need is not None and any(name == need for name, _ in failures):
                    waiting.remove(plan)
                    failures.append((plan.name, dict(failures)[need]))
                continue
            waiting.remove(plan)
            running[task.remote(grids, out, plan, force)] = plan.name
        if not running:
            break
        done, _ = ray.wait(list(running), num_returns=1)
        name = running.pop(done[0])
        try:
            results[name] = ray.get(done[0])
        except RayTaskError as failure:
            failures.append((name, failure))
            logger.error("run %s failed: %s", name, failure.cause)
            continue
        if on_done is not None:
            on_done(results[name], len(results), len(plans))
    if failures:
        name, first = failures[0]
        cause = first.cause
        if isinstance(cause, SacrumDataError):
            others = f" ({len(failures) - 1} other runs failed too)" if len(failures) > 1 else ""
            raise type(cause)(f"run {name}: {cause}{others}") from None
        raise first
    return [results[plan.name] for plan in plans]
