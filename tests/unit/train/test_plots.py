"""Every plot writes a PNG that decodes to a readable picture."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt
import pandas as pd
import pytest

from sacrum_train.errors import TrainConfigError
from sacrum_train.plots import (
    SubjectPanel,
    plot_confusion,
    plot_curves,
    plot_policy,
    plot_subject_panels,
    plot_success_map,
)

ROWS, COLS = 11, 15
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _check_png(path: Path, min_height: int = 100, min_width: int = 100) -> tuple[int, int]:
    assert path.read_bytes()[:8] == PNG_SIGNATURE
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    assert image is not None
    height, width = image.shape[:2]
    assert height > min_height
    assert width > min_width
    return height, width


def _grid() -> tuple[npt.NDArray[np.int64], npt.NDArray[np.bool_], npt.NDArray[np.float64]]:
    rng = np.random.default_rng(0)
    actions = rng.integers(0, 5, (ROWS, COLS))
    goals = np.zeros((ROWS, COLS), dtype=bool)
    goals[5, 2:4] = True
    values = rng.normal(size=(ROWS, COLS))
    return actions, goals, values


@pytest.mark.parametrize("with_values", [False, True])
def test_plot_policy(tmp_path: Path, with_values: bool) -> None:
    actions, goals, values = _grid()
    out = plot_policy(tmp_path / "policy.png", actions, goals, "S01 policy", values if with_values else None)
    assert out == tmp_path / "policy.png"
    _check_png(out, 300, 400)


def test_plot_success_map(tmp_path: Path) -> None:
    _, goals, _ = _grid()
    success = (np.random.default_rng(1).random((ROWS, COLS)) < 0.6).astype(np.float64)
    _check_png(plot_success_map(tmp_path / "nested" / "success.png", success, goals, "S01 success"))


def test_plot_subject_panels_one_row_per_subject(tmp_path: Path) -> None:
    actions, goals, values = _grid()
    success = np.linspace(0, 1, ROWS * COLS).reshape(ROWS, COLS)
    panels: list[SubjectPanel] = [
        ("S29", actions, goals, values, success),
        ("S30", actions, goals, None, None),
        ("S31", actions, goals, values, success),
    ]
    one_height, one_width = _check_png(plot_subject_panels(tmp_path / "one.png", panels[:1]))
    height, width = _check_png(plot_subject_panels(tmp_path / "three.png", panels))
    assert height > 2.5 * one_height
    assert width == one_width
    with pytest.raises(TrainConfigError, match="at least one"):
        plot_subject_panels(tmp_path / "none.png", [])


def test_plot_confusion(tmp_path: Path) -> None:
    _check_png(plot_confusion(tmp_path / "confusion.png", np.array([[90, 3], [2, 25]])))
    _check_png(plot_confusion(tmp_path / "empty.png", np.zeros((2, 2), dtype=np.int64)))
    with pytest.raises(TrainConfigError, match="2x2"):
        plot_confusion(tmp_path / "bad.png", np.zeros((3, 3), dtype=np.int64))


def test_plot_curves(tmp_path: Path) -> None:
    steps = np.arange(0, 1000, 10)
    metrics = pd.DataFrame(
        {
            "step": steps,
            "train/td_loss": np.exp(-steps / 300.0),
            "eval/reachability_median": np.where(steps % 100 == 0, steps / 1000.0, np.nan),
        }
    )
    _check_png(plot_curves(tmp_path / "curves.png", metrics, ["train/td_loss", "eval/reachability_median"]))
    with pytest.raises(TrainConfigError, match=r"missing \['eval/nope'\]"):
        plot_curves(tmp_path / "bad.png", metrics, ["eval/nope"])
