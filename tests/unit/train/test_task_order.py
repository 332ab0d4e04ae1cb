"""`task_order.run_in_order` with Ray stood in for: which runs start when, and what a failure does."""

from __future__ import annotations

import sys
import types
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from sacrum_data.errors import SacrumDataError
from sacrum_train.benchmark import RunPlan
from sacrum_train.config import AgentKind, DQNConfig, SupervisedConfig
from sacrum_train.table import SeedResult
from sacrum_train.task_order import run_in_order


class _TaskError(Exception):
    """Ray's RayTaskError: the task's own exception as `cause`."""

    def __init__(self, cause: Exception) -> None:
        super().__init__(str(cause))
        self.cause = cause


@dataclass
class _Ray:
    """Tasks end in the order they started; `fail` names runs whose task raises."""

    fail: dict[str, Exception] = field(default_factory=dict)
    started: list[str] = field(default_factory=list)
    running_at_start: list[int] = field(default_factory=list)
    ended: list[str] = field(default_factory=list)
    _running: list[str] = field(default_factory=list)

    def remote(self, grids: Path, out: Path, plan: RunPlan, force: bool) -> str:
        self.started.append(plan.name)
        self._running.append(plan.name)
        self.running_at_start.append(len(self._running))
        return plan.name

    def wait(self, refs: list[str], num_returns: int) -> tuple[list[str], list[str]]:
        assert num_returns == 1
        first = next(name for name in self._running if name in refs)
        self._running.remove(first)
        self.ended.append(first)
        return [first], [r for r in refs if r != first]

    def get(self, ref: str) -> SeedResult:
        if ref in self.fail:
            raise _TaskError(self.fail[ref])
        return SeedResult(name=ref, kind=AgentKind.CNN, seed=0, group=ref)


@pytest.fixture
def ray(monkeypatch: pytest.MonkeyPatch) -> _Ray:
    fake = _Ray()
    module = types.ModuleType("ray")
    module.wait = fake.wait  # type: ignore[attr-defined]
    module.get = fake.get  # type: ignore[attr-defined]
    exceptions = types.ModuleType("ray.exceptions")
    exceptions.RayTaskError = _TaskError  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "ray", module)
    monkeypatch.setitem(sys.modules, "ray.exceptions", exceptions)
    return fake


def _plans(seeds: int) -> list[RunPlan]:
    """The benchmark's order: per seed a classifier, the CNN, then an MS-DQN that needs the classifier."""
    plans = []
    for seed in range(seeds):
        classifier = f"classifier-seed{seed}"
        plans += [
            RunPlan(classifier, AgentKind.CLASSIFIER, SupervisedConfig(), "classifier"),
            RunPlan(f"cnn-seed{seed}", AgentKind.CNN, SupervisedConfig(), "CNN"),
            RunPlan(f"ms-dqn-seed{seed}", AgentKind.MS_DQN, DQNConfig(), "MS-DQN", classifier=classifier),
        ]
    return plans


def _run(ray: _Ray, plans: list[RunPlan], slots: int) -> tuple[list[SeedResult], list[str]]:
    reported: list[str] = []

    def on_done(result: SeedResult, done: int, total: int) -> None:
        reported.append(f"{result.name} {done}/{total}")

    results = run_in_order(ray, (Path("grids"), Path("out"), False), plans, slots, on_done)
    return results, reported


def test_a_waiting_run_starts_before_later_seeds_and_never_more_than_the_slots(ray: _Ray) -> None:
    plans = _plans(2)
    results, reported = _run(ray, plans, slots=2)
    # classifier-seed0 and cnn-seed0 start; the MS-DQN waits for its classifier, and takes the first
    # free slot before anything of seed 1 (Ray's own queue would have started classifier-seed1 there).
    assert ray.started == [
        "classifier-seed0",
        "cnn-seed0",
        "ms-dqn-seed0",
        "classifier-seed1",
        "cnn-seed1",
        "ms-dqn-seed1",
    ]
    assert max(ray.running_at_start) == 2
    assert ray.ended[:3] == ["classifier-seed0", "cnn-seed0", "ms-dqn-seed0"]
    assert [r.name for r in results] == [p.name for p in plans]
    assert reported[0] == "classifier-seed0 1/6"
    assert reported[-1].endswith(" 6/6")


def test_one_slot_runs_the_plans_one_after_another(ray: _Ray) -> None:
    _run(ray, _plans(2), slots=1)
    assert ray.started == ray.ended == [p.name for p in _plans(2)]
    assert set(ray.running_at_start) == {1}


def test_a_failed_classifier_skips_its_ms_dqn_runs_the_rest_and_raises_naming_the_run(ray: _Ray) -> None:
    ray.fail["classifier-seed0"] = SacrumDataError("no sacrum bins in the training split")
    with pytest.raises(SacrumDataError) as raised:
        _run(ray, _plans(2), slots=2)
    assert "ms-dqn-seed0" not in ray.started
    assert ray.started == ["classifier-seed0", "cnn-seed0", "classifier-seed1", "cnn-seed1", "ms-dqn-seed1"]
    assert str(raised.value) == (
        "run classifier-seed0: no sacrum bins in the training split (1 other runs failed too)"
    )


def test_a_failure_that_is_not_ours_is_raised_as_ray_gave_it(ray: _Ray) -> None:
    ray.fail["cnn-seed0"] = RuntimeError("CUDA out of memory")
    with pytest.raises(_TaskError, match="CUDA out of memory"):
        _run(ray, _plans(1), slots=2)
    assert ray.started == ["classifier-seed0", "cnn-seed0", "ms-dqn-seed0"]
