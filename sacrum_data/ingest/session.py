"""`session.yaml`: what a subject folder says about itself that cannot be detected."""

from __future__ import annotations

import difflib
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import yaml

from sacrum_data.errors import ConfigError

SESSION_FILE = "session.yaml"
LATENCY_LIMIT_MS = 1000.0
"""video_latency_ms (session.yaml or the command line) must lie within plus or minus this."""


@dataclass(frozen=True)
class SessionSettings:
    """Per-subject settings; every field is optional and overrides what ingest would detect."""

    pose_topic: str | None = None
    """Topic of the probe pose when the recording has several moving candidates."""
    pose_frames: tuple[str, str] | None = None
    """Parent and child frame of the probe pose for TF recordings, e.g. [iiwa_link_0, us_probe]."""
    pose_transform: str | None = None
    """The PLUS sequence's transform that is the probe pose, e.g. ProbeToTracker, when several move."""
    video: str | None = None
    """File name of the video when the folder holds several."""
    poses: str | None = None
    """File or folder name of the pose recording when the folder holds several."""
    video_start_ns: int | None = None
    """Robot-clock time (ns) of the video's first frame, when the grabber gave no timestamps."""
    video_latency_ms: float | None = None
    """How long before its timestamp a frame's image was acquired (the grabber's latency, e.g. from a
    temporal calibration); applied to recorded timestamps and to video_start_ns, not to estimates.
    None: estimated from the image's motion at the sweeps' edges; 0: the recorded times are kept."""
    crop: tuple[int, int, int, int] | None = None
    """The ultrasound image's box on the screen capture: x, y, width, height in pixels."""
    sweeps: int | None = None
    """Number of sweeps in this session's protocol (default 11)."""
    reverse_rows: bool | None = None
    """Make row 0 the last sweep acquired instead of the first."""
    flip_cols: bool | None = None
    """Make column 0 the end where the first sweep ends instead of where it starts."""
    message_types: tuple[tuple[str, str], ...] | None = None
    """Message definitions as .msg text, (type name, text) pairs such as ('iiwa_msgs/msg/CartesianPose',
    'geometry_msgs/PoseStamped pose ...'), for custom types the recording stores no definition of."""


def read_session(folder: Path) -> SessionSettings:
    """Read `folder/session.yaml`; defaults when there is none.

    Raises:
        ConfigError: for YAML that does not parse, an unknown key (the message suggests the near one)
            or a value of the wrong kind.
    """
    path = folder / SESSION_FILE
    if not path.exists():
        return SessionSettings()
    try:
        raw = yaml.safe_load(path.read_text(encoding="utf-8")) or {}
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise ConfigError(f"'{path}' is not valid YAML{where}.") from None
    if not isinstance(raw, dict):
        raise ConfigError(f"'{path}' must be a mapping of keys to values, got {type(raw).__name__}.")
    known = {f.name for f in fields(SessionSettings)}
    for key in raw:
        if key not in known:
            near = difflib.get_close_matches(str(key), known, n=1)
            hint = f" Did you mean '{near[0]}'?" if near else f" Known keys: {', '.join(sorted(known))}."
            raise ConfigError(f"Unknown key '{key}' in '{path}'.{hint}")
    return SessionSettings(**{key: _convert(path, key, value) for key, value in raw.items()})


def _convert(path: Path, key: str, value: Any) -> Any:
    """Check and convert one value to its field's type."""
    if value is None:
        return None
    if key in ("pose_topic", "video", "poses", "pose_transform"):
        return _expect(path, key, value, str, "a string")
    if key in ("reverse_rows", "flip_cols"):
        return _expect(path, key, value, bool, "true or false")
    if key in ("video_start_ns", "sweeps"):
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"'{key}' in '{path}' must be an integer, got {value!r}.")
        return value
    if key == "video_latency_ms":
        bad = isinstance(value, bool) or not isinstance(value, int | float)
        if bad or not -LATENCY_LIMIT_MS <= value <= LATENCY_LIMIT_MS:
            raise ConfigError(
                f"'video_latency_ms' in '{path}' must be a number of ms in [-1000, 1000], got {value!r}."
            )
        return float(value)
    if key == "pose_frames":
        parts = value.split(",") if isinstance(value, str) else value
        if (
            not isinstance(parts, list)
            or len(parts) != 2
            or not all(isinstance(p, str) and p.strip() for p in parts)
        ):
            raise ConfigError(f"'pose_frames' in '{path}' must be [PARENT, CHILD], got {value!r}.")
        return (parts[0].strip(), parts[1].strip())
    if key == "message_types":
        return _message_types(path, value)
    if key == "crop":
        ok = (
            isinstance(value, list)
            and len(value) == 4
            and all(isinstance(v, int) and not isinstance(v, bool) for v in value)
        )
        if not ok or value[2] <= 0 or value[3] <= 0 or value[0] < 0 or value[1] < 0:
            raise ConfigError(f"'crop' in '{path}' must be [x, y, width, height] in pixels, got {value!r}.")
        return tuple(value)
    raise AssertionError(key)  # every known key is handled above


def _message_types(path: Path, value: Any) -> tuple[tuple[str, str], ...]:
    """`{pkg/Type or pkg/msg/Type: .msg text}` -> ((pkg/msg/Type, text), ...); names in ROS 2 spelling."""
    if not isinstance(value, dict) or not value:
        raise ConfigError(
            f"'message_types' in '{path}' must map type names to .msg text, e.g. "
            f"{{iiwa_msgs/msg/CartesianPose: 'geometry_msgs/PoseStamped pose ...'}}, got {value!r}."
        )
    pairs = []
    for name, text in value.items():
        parts = str(name).split("/")
        if len(parts) not in (2, 3) or not all(parts) or (len(parts) == 3 and parts[1] != "msg"):
            raise ConfigError(
                f"'message_types' in '{path}': '{name}' is not a message type name "
                "(pkg/Type or pkg/msg/Type)."
            )
        if not isinstance(text, str) or not text.strip():
            raise ConfigError(f"'message_types' in '{path}': the definition of '{name}' must be .msg text.")
        pairs.append((f"{parts[0]}/msg/{parts[-1]}", text))
    return tuple(pairs)


def _expect(path: Path, key: str, value: Any, kind: type, words: str) -> Any:
    if not isinstance(value, kind):
        raise ConfigError(f"'{key}' in '{path}' must be {words}, got {value!r}.")
    return value
