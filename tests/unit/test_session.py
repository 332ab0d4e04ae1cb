"""session.yaml: known keys, checked values, and a suggestion for a misspelt key."""

from pathlib import Path

import pytest

from sacrum_data.errors import ConfigError
from sacrum_data.session import SessionSettings, read_session


def test_missing_file_gives_defaults(tmp_path: Path) -> None:
    assert read_session(tmp_path) == SessionSettings()


def test_values_are_converted(tmp_path: Path) -> None:
    (tmp_path / "session.yaml").write_text(
        "pose_topic: /iiwa/state/CartesianPose\npose_frames: iiwa_link_0, us_probe\n"
        "video_start_ns: 1700000000123456789\ncrop: [262, 52, 290, 520]\nsweeps: 9\nflip_cols: true\n"
        "video_latency_ms: 85\n"
    )
    settings = read_session(tmp_path)
    assert settings.pose_topic == "/iiwa/state/CartesianPose"
    assert settings.pose_frames == ("iiwa_link_0", "us_probe")
    assert settings.video_start_ns == 1700000000123456789
    assert settings.crop == (262, 52, 290, 520)
    assert settings.sweeps == 9
    assert settings.flip_cols is True
    assert settings.video_latency_ms == 85.0


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("pose_topc: /a\n", "Unknown key 'pose_topc' in '.*session.yaml'. Did you mean 'pose_topic'?"),
        ("crop: [1, 2, 3]\n", "'crop' in .* must be \\[x, y, width, height\\]"),
        ("sweeps: eleven\n", "'sweeps' in .* must be an integer"),
        ("flip_cols: 1\n", "'flip_cols' in .* must be true or false"),
        ("video_latency_ms: 5000\n", "'video_latency_ms' in .* must be a number of ms"),
        ("pose_frames: [a]\n", "'pose_frames' in .* must be \\[PARENT, CHILD\\]"),
        ("crop: [1, 2\n", "is not valid YAML at line"),
        ("- a\n- b\n", "must be a mapping"),
    ],
)
def test_bad_settings_name_the_file_and_the_problem(tmp_path: Path, text: str, message: str) -> None:
    (tmp_path / "session.yaml").write_text(text)
    with pytest.raises(ConfigError, match=message):
        read_session(tmp_path)
