"""Hyperparameters: defaults < config file < command line, type coercion, the errors, the variants."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import pytest

from sacrum_train.config import (
    AgentKind,
    DQNConfig,
    SupervisedConfig,
    build_config,
    describe_config,
    read_config_file,
    resolve_device,
    variant_defaults,
)
from sacrum_train.errors import TrainConfigError


def _yaml(tmp_path: Path, text: str, name: str = "config.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def test_the_command_line_beats_the_file_which_beats_the_defaults(tmp_path: Path) -> None:
    file = _yaml(tmp_path, "steps: 500\nlr: 0.01\nimage_size: 32x48\n")
    config = build_config(DQNConfig, DQNConfig(), file, {"steps": 200, "seed": None, "batch_size": 16})
    assert config.steps == 200  # command line over file
    assert config.lr == 0.01  # file over default
    assert config.image_size == (32, 48)
    assert config.batch_size == 16
    assert config.seed == DQNConfig().seed  # None: not given
    assert config.gamma == DQNConfig().gamma


def test_the_base_is_the_variants_defaults() -> None:
    config = build_config(DQNConfig, variant_defaults(AgentKind.MS_DQN), None, {"steps": 10})
    assert (config.frame_history, config.action_memory, config.n_actions, config.steps) == (3, 5, 4, 10)


def test_variant_defaults_differ_only_in_memory_and_actions() -> None:
    v, m, ms = (variant_defaults(k) for k in (AgentKind.V_DQN, AgentKind.M_DQN, AgentKind.MS_DQN))
    assert (v.frame_history, v.action_memory, v.n_actions) == (1, 0, 5)
    assert (m.frame_history, m.action_memory, m.n_actions) == (3, 5, 5)
    assert (ms.frame_history, ms.action_memory, ms.n_actions) == (3, 5, 4)
    for variant in (m, ms):
        assert dataclasses.replace(variant, frame_history=1, action_memory=0, n_actions=5) == v
    with pytest.raises(TrainConfigError, match="not a DQN variant"):
        variant_defaults(AgentKind.CNN)


@pytest.mark.parametrize(
    ("value", "expected"),
    [("32x32", (32, 32)), ("24X16", (24, 16)), ("32,48", (32, 48)), ([16, 24], (16, 24)), ((8, 8), (8, 8))],
)
def test_image_size_is_read_from_text_or_a_list(value: Any, expected: tuple[int, int]) -> None:
    assert (
        build_config(SupervisedConfig, SupervisedConfig(), None, {"image_size": value}).image_size == expected
    )


@pytest.mark.parametrize("value", ["32", "32x32x3", "32xab", "0x0", "16x-4", 32, ["a", "b"]])
def test_a_bad_image_size_is_one_clear_error(value: Any) -> None:
    with pytest.raises(
        TrainConfigError, match=r"command line: 'image_size' must be 2 positive numbers, e\.g\. 64x64"
    ):
        build_config(SupervisedConfig, SupervisedConfig(), None, {"image_size": value})


def test_numbers_are_coerced_from_text_and_ints() -> None:
    config = build_config(DQNConfig, DQNConfig(), None, {"steps": "300", "lr": 1, "gamma": "0.9"})
    assert (config.steps, config.lr, config.gamma) == (300, 1.0, 0.9)
    assert isinstance(config.lr, float)


@pytest.mark.parametrize(
    ("key", "value", "words"),
    [
        ("steps", "many", "'steps' must be an? int; got 'many'"),
        ("lr", [1], "'lr' must be a float"),
        ("steps", 1.5, "'steps' must be a whole number; got 1.5"),
        ("steps", True, "'steps' must be a whole number; got True"),
        ("time_limit_terminal", "yes", "'time_limit_terminal' must be true or false; got 'yes'"),
        ("end_on_incorrect_stop", 1, "'end_on_incorrect_stop' must be true or false; got 1"),
    ],
)
def test_wrong_types_are_refused(key: str, value: Any, words: str) -> None:
    with pytest.raises(TrainConfigError, match=words.replace("(", r"\(").replace("[", r"\[")):
        build_config(DQNConfig, DQNConfig(), None, {key: value})


def test_booleans_come_from_yaml(tmp_path: Path) -> None:
    file = _yaml(tmp_path, "time_limit_terminal: true\nend_on_incorrect_stop: no\n")
    config = build_config(DQNConfig, DQNConfig(), file, {})
    assert config.time_limit_terminal is True
    assert config.end_on_incorrect_stop is False


def test_an_unknown_key_suggests_the_near_one(tmp_path: Path) -> None:
    file = _yaml(tmp_path, "learning_start: 10\n")
    with pytest.raises(
        TrainConfigError, match=r"unknown option 'learning_start'; did you mean 'learning_starts'\?"
    ):
        build_config(DQNConfig, DQNConfig(), file, {})
    with pytest.raises(TrainConfigError, match=r"command line: unknown option 'zzz'; keys: \["):
        build_config(DQNConfig, DQNConfig(), None, {"zzz": 1})


def test_dashed_keys_name_the_same_option(tmp_path: Path) -> None:
    file = _yaml(tmp_path, "learning-starts: 10\n")
    assert build_config(DQNConfig, DQNConfig(), file, {}).learning_starts == 10


def test_a_key_of_the_other_trainer_is_unknown(tmp_path: Path) -> None:
    file = _yaml(tmp_path, "gamma: 0.5\n")
    with pytest.raises(TrainConfigError, match=r"config file '.*config\.yaml': unknown option 'gamma'"):
        build_config(SupervisedConfig, SupervisedConfig(), file, {})


def test_json_config_files_are_read(tmp_path: Path) -> None:
    file = tmp_path / "config.json"
    file.write_text(json.dumps({"steps": 7, "image_size": [16, 16]}), encoding="utf-8")
    assert read_config_file(file) == {"steps": 7, "image_size": [16, 16]}
    assert build_config(SupervisedConfig, SupervisedConfig(), file, {}).image_size == (16, 16)


def test_an_empty_file_changes_nothing(tmp_path: Path) -> None:
    assert build_config(DQNConfig, DQNConfig(), _yaml(tmp_path, ""), {}) == DQNConfig()


@pytest.mark.parametrize(
    ("name", "text", "words"),
    [
        ("bad.yaml", "steps: [1\n", "is not valid: while parsing a flow sequence"),
        ("bad.json", "{steps: 1}", "is not valid: Expecting property name"),
        ("list.yaml", "- steps\n- 1\n", "must hold a mapping of option: value"),
    ],
)
def test_bad_config_files_are_one_line_errors(tmp_path: Path, name: str, text: str, words: str) -> None:
    with pytest.raises(TrainConfigError, match=words) as caught:
        read_config_file(_yaml(tmp_path, text, name))
    assert "\n" not in str(caught.value)


def test_a_missing_config_file_is_named(tmp_path: Path) -> None:
    with pytest.raises(TrainConfigError, match=r"Cannot read config file '.*nothere\.yaml'"):
        read_config_file(tmp_path / "nothere.yaml")


def test_describe_config_lists_every_option_with_its_default_and_help() -> None:
    lines = describe_config(DQNConfig, variant_defaults(AgentKind.M_DQN)).splitlines()
    assert len(lines) == len(dataclasses.fields(DQNConfig))
    height, width = DQNConfig().image_size
    assert any(line.startswith(f"image_size = {height}x{width}: Training frame size") for line in lines)
    assert any(line.startswith("frame_history = 3: ") for line in lines)


def test_resolve_device(monkeypatch: pytest.MonkeyPatch) -> None:
    import torch

    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    assert resolve_device("auto") == "cpu"
    assert resolve_device("cpu") == "cpu"
    with pytest.raises(TrainConfigError, match="--device cuda was asked for, but torch sees no CUDA device"):
        resolve_device("cuda")
    with pytest.raises(TrainConfigError, match="Unknown device 'tpu': use auto, cpu or cuda"):
        resolve_device("tpu")
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    assert resolve_device("auto") == "cuda"
    assert resolve_device("cuda:1") == "cuda:1"
