"""The notebooks in notebooks/ executed top to bottom on a tiny dataset and a tiny trained run (any cell
error fails the test), and the committed notebooks kept without outputs."""

from __future__ import annotations

import json
import sys
from collections.abc import Iterator
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient
from typer.testing import CliRunner

from sacrum_train.cli import app
from tests.train_fixtures import one_torch_thread, write_train_dataset

NOTEBOOKS = Path(__file__).resolve().parents[2] / "notebooks"
DATASET_TOUR = NOTEBOOKS / "01_dataset_tour.ipynb"
RESULTS_TOUR = NOTEBOOKS / "02_results_tour.ipynb"
KERNEL = "sacrum-nav-test"
"""A kernel spec of the test's own: the kernel is this interpreter, whatever kernels the machine has."""
TINY_DQN = {
    "n_envs": 4,
    "learning_starts": 16,
    "batch_size": 8,
    "train_freq": 2,
    "target_update": 16,
    "eval_every": 16,
    "buffer_size": 256,
    "eval_actions": 8,
}
"""A DQN budget that makes updates and two validations in 32 steps."""


@pytest.fixture(autouse=True, scope="module")
def _one_thread() -> Iterator[None]:
    yield from one_torch_thread()


@pytest.fixture(scope="module")
def work(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("notebooks")


@pytest.fixture(scope="module")
def grids(work: Path) -> Path:
    """4 subjects of 4 x 5 bins (2 frames of 24 x 24 px), labelled; S01, S02 train, S03 val, S04 test."""
    return write_train_dataset(work / "grids")


@pytest.fixture(scope="module")
def run(work: Path, grids: Path) -> Path:
    """An MS-DQN run with its own stop classifier, trained and scored through the CLI on a tiny budget."""
    config = work / "tiny.yaml"
    config.write_text("".join(f"{key}: {value}\n" for key, value in TINY_DQN.items()), encoding="utf-8")
    out = work / "runs" / "ms-dqn"
    args = ["ms-dqn", str(grids), "--out", str(out), "--steps", "32", "--classifier-steps", "4"]
    result = CliRunner().invoke(app, [*args, "--image-size", "16x16", "--config", str(config), "-q"])
    assert result.exit_code == 0, f"{result.output}\n{result.exception!r}"
    return out


@pytest.fixture
def kernel_env(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A kernel spec for this interpreter and Jupyter's and IPython's folders, all in `tmp_path`."""
    spec = tmp_path / "jupyter" / "kernels" / KERNEL
    spec.mkdir(parents=True)
    argv = [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"]
    kernel = {"argv": argv, "display_name": "sacrum-nav tests", "language": "python"}
    (spec / "kernel.json").write_text(json.dumps(kernel), encoding="utf-8")
    monkeypatch.setenv("JUPYTER_PATH", str(tmp_path / "jupyter"))
    monkeypatch.setenv("JUPYTER_RUNTIME_DIR", str(tmp_path / "runtime"))
    monkeypatch.setenv("IPYTHONDIR", str(tmp_path / "ipython"))
    monkeypatch.setenv("MPLBACKEND", "module://matplotlib_inline.backend_inline")
    return tmp_path


def _read(path: Path) -> nbformat.NotebookNode:
    notebook: nbformat.NotebookNode = nbformat.read(path, as_version=4)  # type: ignore[no-untyped-call]
    return notebook


def _execute(path: Path, cwd: Path) -> nbformat.NotebookNode:
    """Run every cell of the notebook at `path` in a fresh kernel started in `cwd`; a cell error raises."""
    notebook = _read(path)
    client = NotebookClient(
        notebook, kernel_name=KERNEL, timeout=120, resources={"metadata": {"path": str(cwd)}}
    )
    client.execute()
    return notebook


def _images(notebook: nbformat.NotebookNode) -> int:
    return sum(
        "image/png" in output.get("data", {}) for cell in notebook.cells for output in cell.get("outputs", [])
    )


def test_the_dataset_tour_runs_on_a_tiny_dataset(
    grids: Path, kernel_env: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("SACRUM_GRIDS", str(grids))
    notebook = _execute(DATASET_TOUR, kernel_env)
    assert _images(notebook) >= 5  # trajectory, bin frames, clock, contact sheet, sacrum share


def test_the_results_tour_runs_on_a_tiny_run(
    grids: Path, run: Path, kernel_env: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("SACRUM_GRIDS", str(grids))
    monkeypatch.setenv("SACRUM_RUN", str(run))
    notebook = _execute(RESULTS_TOUR, kernel_env)
    assert _images(notebook) >= 4  # curves, the stop classifier's curves, policy maps, failures
    markdown = [
        output["data"]["text/markdown"]
        for cell in notebook.cells
        for output in cell.get("outputs", [])
        if "text/markdown" in output.get("data", {})
    ]
    assert any("| MS-DQN |" in text for text in markdown)


@pytest.mark.parametrize("path", [DATASET_TOUR, RESULTS_TOUR], ids=lambda p: p.name)
def test_committed_notebooks_have_no_outputs(path: Path) -> None:
    notebook = _read(path)
    nbformat.validate(notebook)
    dirty = [
        i
        for i, cell in enumerate(notebook.cells)
        if cell.cell_type == "code" and (cell.outputs or cell.execution_count is not None)
    ]
    assert not dirty, f"{path.name}: cells {dirty} hold outputs; clear them before committing"
    assert notebook.metadata["kernelspec"]["name"] == "python3"
